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

/// `sh -c script` in namespace `ns`, with its own /dev/shm and iceoryx2
/// directory (tmpfs, in the mount namespace `ip netns exec` makes): one
/// host's shared memory. Arguments added to the command are the script's
/// `$0`, `$1`, ….
pub fn host_shell(ns: &str, script: &str) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, "sh", "-c"]).arg(format!(
        "mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && \
         mount -t tmpfs tmpfs /tmp/iceoryx2 || exit 1; {script}"
    ));
    c
}
