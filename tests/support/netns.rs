//! Two network namespaces joined by a veth pair, with an address in each:
//! the "hosts" of `tests/hosts.rs` and `benches/hosts.rs`.

use std::process::Command;

/// `ip args…`, or its error output.
pub fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

/// Makes namespaces `ns`, joined by the veth ends `veth` (one in each), with
/// `addr[i]/24` on end i and every link up; or why not (not root, no `ip`).
pub fn make_pair(ns: [&str; 2], veth: [&str; 2], addr: [&str; 2]) -> Result<(), String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("not root: network namespaces need root".into());
    }
    ip(&["netns", "add", ns[0]])?;
    ip(&["netns", "add", ns[1]])?;
    ip(&["link", "add", veth[0], "type", "veth", "peer", "name", veth[1]])?;
    for i in 0..2 {
        ip(&["link", "set", veth[i], "netns", ns[i]])?;
        ip(&["-n", ns[i], "addr", "add", &format!("{}/24", addr[i]), "dev", veth[i]])?;
        ip(&["-n", ns[i], "link", "set", veth[i], "up"])?;
        ip(&["-n", ns[i], "link", "set", "lo", "up"])?;
    }
    Ok(())
}

/// Deletes the namespaces (and so the veth pair between them).
pub fn delete(ns: [&str; 2]) {
    for n in ns {
        let _ = ip(&["netns", "del", n]);
    }
}
