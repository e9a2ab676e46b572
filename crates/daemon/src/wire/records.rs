//! The payload's records: their `#[repr(C)]` layout, the [`Encode`]
//! trait that writes them once into a (possibly uninitialised) buffer, the
//! owned [`Payload`], and [`PayloadView`], the typed slices a receiver
//! reads in place once [`super::check_payload`] has passed them.

use std::mem::{MaybeUninit, size_of};

use bytemuck::{Pod, Zeroable};

use super::{AlignedBytes, Name};
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{FusedTrack, Label, Source, State, StateCov, Track};

/// The counts that fix a payload's layout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct PayloadHead {
    pub tracks: u32,
    pub components: u32,
    pub sources: u32,
    pub contributors: u32,
}

/// A track: its label, existence probability, and where its components
/// and sources start in their sections.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct TrackRecord {
    /// `[birth scan, index]`.
    pub label: [u32; 2],
    pub existence: f64,
    pub first_component: u32,
    pub components: u32,
    pub first_source: u32,
    pub sources: u32,
}

/// One weighted Gaussian component of a track's density.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct WireComponent {
    pub weight: f64,
    pub mean: [f64; 4],
    /// Row-major 4 × 4 covariance.
    pub cov: [f64; 16],
}

/// A local track a consensus track was fused from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct SourceRecord {
    /// 1: a sensor, 2: a fusion node (by its index in the network).
    pub kind: u32,
    pub id: u32,
    /// Its label in that source, `[birth scan, index]`.
    pub label: [u32; 2],
}

const _: () = {
    // The layout the module documentation promises.
    assert!(size_of::<PayloadHead>() == 16);
    assert!(size_of::<TrackRecord>() == 32);
    assert!(size_of::<WireComponent>() == 168);
    assert!(size_of::<SourceRecord>() == 16);
    assert!(size_of::<Name>() == 32);
};

impl SourceRecord {
    fn new(source: Source, label: Label) -> Self {
        let (kind, id) = match source {
            Source::Sensor(id) => (1, id),
            Source::Fusion(index) => (2, index),
        };
        Self {
            kind,
            id,
            label: [label.birth_scan, label.index],
        }
    }

    /// The source and label; only called on records [`super::view`] accepted.
    pub fn source(&self) -> (Source, Label) {
        let source = if self.kind == 1 {
            Source::Sensor(self.id)
        } else {
            Source::Fusion(self.id)
        };
        (source, Label::new(self.label[0], self.label[1]))
    }
}

impl WireComponent {
    fn from_component(c: &Component<4>) -> Self {
        // nalgebra stores columns: row-major entry (r, c) is column c's row r.
        let cols = c.cov.data.0;
        Self {
            weight: c.weight,
            mean: c.mean.data.0[0],
            cov: std::array::from_fn(|k| cols[k % 4][k / 4]),
        }
    }

    fn to_component(self) -> Component<4> {
        Component::new(
            self.weight,
            State::from_column_slice(&self.mean),
            StateCov::from_row_slice(&self.cov),
        )
    }
}

/// The counts of a payload to be written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub tracks: usize,
    pub components: usize,
    pub sources: usize,
    pub contributors: usize,
}

/// Byte offsets of the sections, and the payload's length.
pub(super) struct Sections {
    pub tracks: usize,
    pub order: usize,
    pub components: usize,
    pub sources: usize,
    pub contributors: usize,
    pub end: usize,
}

impl Counts {
    /// Where each section starts; None if the length overflows.
    pub(super) fn sections(&self) -> Option<Sections> {
        let tracks = size_of::<PayloadHead>();
        let order = tracks.checked_add(self.tracks.checked_mul(size_of::<TrackRecord>())?)?;
        let components = order.checked_add(self.tracks.checked_add(self.tracks % 2)?.checked_mul(4)?)?;
        let sources = components.checked_add(self.components.checked_mul(size_of::<WireComponent>())?)?;
        let contributors = sources.checked_add(self.sources.checked_mul(size_of::<SourceRecord>())?)?;
        let end = contributors.checked_add(self.contributors.checked_mul(size_of::<Name>())?)?;
        Some(Sections {
            tracks,
            order,
            components,
            sources,
            contributors,
            end,
        })
    }

    /// The payload's length in bytes (`usize::MAX` if it would overflow,
    /// which no size bound admits).
    pub fn encoded_len(&self) -> usize {
        self.sections().map_or(usize::MAX, |s| s.end)
    }
}

/// Something that can be written as a payload.
pub trait Encode {
    /// The counts [`Encode::write`] will write.
    fn counts(&self) -> Counts;
    /// Writes every track, then every contributor.
    fn write(&self, w: &mut RecordWriter<'_>);
}

/// Encoded length of a message (the size known before loaning a buffer).
pub fn encoded_len(msg: &impl Encode) -> usize {
    msg.counts().encoded_len()
}

/// A sensor's posterior: tracks without sources or contributors.
pub struct Posterior<'a>(pub &'a [Track]);

/// A fusion node's consensus: tracks with their sources, and the inputs
/// that contributed.
pub struct Consensus<'a> {
    pub tracks: &'a [FusedTrack],
    pub contributors: &'a [String],
}

impl Encode for Posterior<'_> {
    fn counts(&self) -> Counts {
        Counts {
            tracks: self.0.len(),
            components: self.0.iter().map(|t| t.density.components.len()).sum(),
            sources: 0,
            contributors: 0,
        }
    }

    fn write(&self, w: &mut RecordWriter<'_>) {
        for t in self.0 {
            w.track(
                t.label,
                t.existence,
                t.density.components.iter().map(WireComponent::from_component),
                std::iter::empty(),
            );
        }
    }
}

impl Encode for Consensus<'_> {
    fn counts(&self) -> Counts {
        Counts {
            tracks: self.tracks.len(),
            components: self.tracks.iter().map(|f| f.track.density.components.len()).sum(),
            sources: self.tracks.iter().map(|f| f.sources.len()).sum(),
            contributors: self.contributors.len(),
        }
    }

    fn write(&self, w: &mut RecordWriter<'_>) {
        for f in self.tracks {
            w.track(
                f.track.label,
                f.track.existence,
                f.track.density.components.iter().map(WireComponent::from_component),
                f.sources.iter().map(|&(s, l)| SourceRecord::new(s, l)),
            );
        }
        for name in self.contributors {
            w.contributor(name);
        }
    }
}

/// A track as an owned value: what [`super::decode`] returns, and what tests build
/// to say anything at all (including what a sender never would).
#[derive(Clone, Debug, PartialEq)]
pub struct WireTrack {
    pub label: [u32; 2],
    pub existence: f64,
    pub components: Vec<WireComponent>,
    /// `(source, [birth scan, index])` of contributing tracks.
    pub sources: Vec<(Source, [u32; 2])>,
}

/// A payload as an owned value.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Payload {
    pub tracks: Vec<WireTrack>,
    pub contributors: Vec<String>,
}

impl WireTrack {
    /// A track with the local tracks it was fused from.
    pub fn new(track: &Track, sources: &[(Source, Label)]) -> Self {
        Self {
            label: [track.label.birth_scan, track.label.index],
            existence: track.existence,
            components: track
                .density
                .components
                .iter()
                .map(WireComponent::from_component)
                .collect(),
            sources: sources.iter().map(|(s, l)| (*s, [l.birth_scan, l.index])).collect(),
        }
    }

    pub fn to_track(&self) -> Track {
        Track {
            label: Label::new(self.label[0], self.label[1]),
            existence: self.existence,
            density: Mixture::new(self.components.iter().map(|c| c.to_component()).collect()),
        }
    }

    pub fn to_fused(&self) -> FusedTrack {
        FusedTrack {
            track: self.to_track(),
            sources: self.sources.iter().map(|(s, l)| (*s, Label::new(l[0], l[1]))).collect(),
        }
    }
}

impl Payload {
    /// A sensor's posterior.
    pub fn from_tracks(tracks: &[Track]) -> Self {
        Self {
            tracks: tracks.iter().map(|t| WireTrack::new(t, &[])).collect(),
            contributors: Vec::new(),
        }
    }

    /// A fusion node's consensus.
    pub fn from_fused(tracks: &[FusedTrack], contributors: Vec<String>) -> Self {
        Self {
            tracks: tracks.iter().map(|f| WireTrack::new(&f.track, &f.sources)).collect(),
            contributors,
        }
    }
}

impl Encode for Payload {
    fn counts(&self) -> Counts {
        Counts {
            tracks: self.tracks.len(),
            components: self.tracks.iter().map(|t| t.components.len()).sum(),
            sources: self.tracks.iter().map(|t| t.sources.len()).sum(),
            contributors: self.contributors.len(),
        }
    }

    fn write(&self, w: &mut RecordWriter<'_>) {
        for t in &self.tracks {
            w.track(
                Label::new(t.label[0], t.label[1]),
                t.existence,
                t.components.iter().copied(),
                t.sources
                    .iter()
                    .map(|&(s, l)| SourceRecord::new(s, Label::new(l[0], l[1]))),
            );
        }
        for name in &self.contributors {
            w.contributor(name);
        }
    }
}

/// Writes a payload's records into a buffer of exactly the payload's length.
/// Writing more than the counts said is refused (the writer then fails
/// when it finishes), never written past the buffer.
pub struct RecordWriter<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    at: Sections,
    counts: Counts,
    written: Counts,
    /// `(label, track index)`, sorted at the end into the label order.
    labels: Vec<([u32; 2], u32)>,
    overrun: bool,
}

impl<'a> RecordWriter<'a> {
    fn new(buf: &'a mut [MaybeUninit<u8>], counts: Counts) -> Result<Self, EncodeError> {
        let at = counts.sections().ok_or(EncodeError::TooLarge)?;
        if at.end != buf.len() {
            return Err(EncodeError::Size {
                len: buf.len(),
                needed: at.end,
            });
        }
        if [counts.tracks, counts.components, counts.sources, counts.contributors]
            .iter()
            .any(|&n| u32::try_from(n).is_err())
        {
            return Err(EncodeError::TooLarge);
        }
        Ok(Self {
            buf,
            at,
            counts,
            written: Counts::default(),
            labels: Vec::with_capacity(counts.tracks),
            overrun: false,
        })
    }

    fn put<T: Pod>(&mut self, offset: usize, record: &T) {
        let slot = &mut self.buf[offset..offset + size_of::<T>()];
        // SAFETY: `slot` is `size_of::<T>()` bytes of the buffer, and an
        // unaligned write needs no alignment. (A typed store, where a byte
        // copy of each record would cost a call to memcpy.)
        unsafe { slot.as_mut_ptr().cast::<T>().write_unaligned(*record) }
    }

    /// Writes one track with its components and sources.
    pub fn track(
        &mut self,
        label: Label,
        existence: f64,
        components: impl Iterator<Item = WireComponent>,
        sources: impl Iterator<Item = SourceRecord>,
    ) {
        if self.overrun || self.written.tracks == self.counts.tracks {
            self.overrun = true;
            return;
        }
        let (first_component, first_source) = (self.written.components, self.written.sources);
        for c in components {
            if self.written.components == self.counts.components {
                self.overrun = true;
                return;
            }
            self.put(
                self.at.components + self.written.components * size_of::<WireComponent>(),
                &c,
            );
            self.written.components += 1;
        }
        for s in sources {
            if self.written.sources == self.counts.sources {
                self.overrun = true;
                return;
            }
            self.put(self.at.sources + self.written.sources * size_of::<SourceRecord>(), &s);
            self.written.sources += 1;
        }
        let index = self.written.tracks;
        let record = TrackRecord {
            label: [label.birth_scan, label.index],
            existence,
            first_component: first_component as u32,
            components: (self.written.components - first_component) as u32,
            first_source: first_source as u32,
            sources: (self.written.sources - first_source) as u32,
        };
        self.put(self.at.tracks + index * size_of::<TrackRecord>(), &record);
        self.labels.push((record.label, index as u32));
        self.written.tracks += 1;
    }

    /// Writes one contributor's name (cut at [`super::NAME_LEN`] bytes, on a
    /// character boundary).
    pub fn contributor(&mut self, name: &str) {
        if self.overrun || self.written.contributors == self.counts.contributors {
            self.overrun = true;
            return;
        }
        self.put(
            self.at.contributors + self.written.contributors * size_of::<Name>(),
            &Name::from(name),
        );
        self.written.contributors += 1;
    }

    /// Writes the head and the label order; fails unless exactly the
    /// counts were written (then every byte of the buffer is initialised).
    fn finish(mut self) -> Result<(), EncodeError> {
        if self.overrun || self.written != self.counts {
            return Err(EncodeError::Counts {
                said: self.counts,
                wrote: self.written,
            });
        }
        let head = PayloadHead {
            tracks: self.counts.tracks as u32,
            components: self.counts.components as u32,
            sources: self.counts.sources as u32,
            contributors: self.counts.contributors as u32,
        };
        self.put(0, &head);
        let mut labels = std::mem::take(&mut self.labels);
        labels.sort_unstable();
        let mut at = self.at.order;
        for (_, index) in &labels {
            self.put(at, index);
            at += 4;
        }
        if labels.len() % 2 == 1 {
            self.put(at, &0u32);
        }
        Ok(())
    }
}

/// Why a payload could not be encoded into its buffer.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("buffer of {len} bytes for a payload of {needed}")]
    Size { len: usize, needed: usize },
    #[error("more records than the format can count")]
    TooLarge,
    #[error("the message said it had {said:?} records and wrote {wrote:?}")]
    Counts { said: Counts, wrote: Counts },
}

/// Encodes `msg` into `buf` (exactly [`encoded_len`] bytes) and returns the
/// CRC-32 of what was written. Every byte of `buf` is initialised on
/// success.
pub fn encode_into(msg: &impl Encode, buf: &mut [MaybeUninit<u8>]) -> Result<u32, EncodeError> {
    let mut w = RecordWriter::new(buf, msg.counts())?;
    msg.write(&mut w);
    w.finish()?;
    // SAFETY: `finish` succeeded, so every section was written whole and
    // the sections cover the buffer; MaybeUninit<u8> has the layout of u8.
    let bytes = unsafe { std::slice::from_raw_parts(buf.as_ptr().cast::<u8>(), buf.len()) };
    Ok(crc32fast::hash(bytes))
}

/// Encodes into a fresh vector (tests, benchmarks and non-IPC transports).
pub fn encode_to_vec(msg: &impl Encode) -> (Vec<u8>, u32) {
    let mut words = AlignedBytes::zeroed(encoded_len(msg));
    let crc = encode_into(msg, words.as_uninit_mut()).expect("a message writes what it counts");
    (words.to_vec(), crc)
}

/// A validated payload, borrowed where it lies: every value has passed the
/// checks of [`super::check_payload`], so a reader may use it as it is.
#[derive(Clone, Copy, Debug)]
pub struct PayloadView<'a> {
    pub tracks: &'a [TrackRecord],
    /// Track indices by increasing label.
    pub label_order: &'a [u32],
    pub components: &'a [WireComponent],
    pub sources: &'a [SourceRecord],
    pub contributors: &'a [Name],
}

impl<'a> PayloadView<'a> {
    /// The components of a track of this view.
    pub fn components_of(&self, t: &TrackRecord) -> &'a [WireComponent] {
        let first = t.first_component as usize;
        &self.components[first..first + t.components as usize]
    }

    /// The sources of a track of this view.
    pub fn sources_of(&self, t: &TrackRecord) -> &'a [SourceRecord] {
        let first = t.first_source as usize;
        &self.sources[first..first + t.sources as usize]
    }

    /// The track labelled `label`, by binary search over the label order.
    pub fn find(&self, label: [u32; 2]) -> Option<&'a TrackRecord> {
        let tracks = self.tracks;
        self.label_order
            .binary_search_by(|&i| tracks[i as usize].label.cmp(&label))
            .ok()
            .map(|k| &tracks[self.label_order[k] as usize])
    }

    /// The tracks as the filters and fusion hold them (the one copy a
    /// receiver makes, into its own memory).
    pub fn to_tracks(&self) -> Vec<Track> {
        self.tracks
            .iter()
            .map(|t| Track {
                label: Label::new(t.label[0], t.label[1]),
                existence: t.existence,
                density: Mixture::new(self.components_of(t).iter().map(|c| c.to_component()).collect()),
            })
            .collect()
    }

    /// The names of the contributors.
    pub fn contributor_names(&self) -> Vec<String> {
        self.contributors.iter().map(|n| n.as_str().to_string()).collect()
    }

    /// The payload as an owned value.
    pub fn to_payload(&self) -> Payload {
        Payload {
            tracks: self
                .tracks
                .iter()
                .map(|t| WireTrack {
                    label: t.label,
                    existence: t.existence,
                    components: self.components_of(t).to_vec(),
                    sources: self
                        .sources_of(t)
                        .iter()
                        .map(|s| {
                            let (source, label) = s.source();
                            (source, [label.birth_scan, label.index])
                        })
                        .collect(),
                })
                .collect(),
            contributors: self.contributor_names(),
        }
    }
}
