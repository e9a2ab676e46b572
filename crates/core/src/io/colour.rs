//! Colours that follow from what is drawn, never from the order things are
//! met: a label has one colour in `tracks.svg`, the live map, its replay
//! and a Foxglove scene, on every load.

/// Distinct hues for labels (no grey: grey is the truth's and the PHD's).
pub const LABEL_PALETTE: [[u8; 3]; 19] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
    [57, 59, 121],
    [173, 73, 74],
    [99, 121, 57],
    [140, 109, 49],
    [123, 65, 115],
    [82, 84, 163],
    [206, 109, 189],
    [49, 130, 189],
    [230, 85, 13],
    [49, 163, 84],
];

/// The colour of label `[birth scan, index]`: a palette entry picked by a
/// mix of both numbers (SplitMix64's finaliser), so that labels born in
/// the same scan, or with the same index, rarely share a colour.
pub fn label_rgb(label: [u32; 2]) -> [u8; 3] {
    let mut z = (u64::from(label[0]) << 32 | u64::from(label[1])).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    LABEL_PALETTE[(z % LABEL_PALETTE.len() as u64) as usize]
}

/// [`label_rgb`] as CSS's `#rrggbb`.
pub fn label_hex(label: [u32; 2]) -> String {
    let [r, g, b] = label_rgb(label);
    format!("#{r:02x}{g:02x}{b:02x}")
}
