//! Whether the sim's router is open to anyone. Without the access control of
//! docs/rehearsal.md "TLS and access control" the sim cannot tell a vehicle from whoever reaches its port
//! (docs/architecture.md#trust-boundary: such a client can claim a vehicle id
//! before its agent does, or send operator overrides), so a router listening
//! beyond loopback without the ACL says so when it starts.

use std::net::IpAddr;
use zenoh::Config;

/// The warning for a router configured by `cfg`, naming the endpoints it
/// listens on beyond loopback while its ACL is off; `None` when it listens on
/// loopback only or enforces the ACL.
pub fn open_warning(cfg: &Config) -> Option<String> {
    let acl = cfg
        .get_json("access_control/enabled")
        .is_ok_and(|v| v.trim() == "true");
    if acl {
        return None;
    }
    let listen: serde_json::Value =
        serde_json::from_str(&cfg.get_json("listen/endpoints").ok()?).ok()?;
    // Either a list or one list per mode; the sim is the router.
    let endpoints = listen.get("router").unwrap_or(&listen).as_array()?;
    let open: Vec<&str> = endpoints
        .iter()
        .filter_map(serde_json::Value::as_str)
        .filter(|ep| !loopback(ep))
        .collect();
    (!open.is_empty()).then(|| {
        format!(
            "listening on {} without the access control: anyone who reaches this port \
             can claim a vehicle or send operator overrides; see docs/rehearsal.md \"TLS and access control\"",
            open.join(", ")
        )
    })
}

/// Whether a Zenoh endpoint (`tcp/127.0.0.1:7447`, `tls/[::1]:7447#…`) names
/// a loopback address; anything it cannot read counts as open.
fn loopback(endpoint: &str) -> bool {
    let Some((_, address)) = endpoint.split_once('/') else {
        return false;
    };
    let address = address.split(['?', '#']).next().unwrap_or_default();
    let Some((host, _port)) = address.rsplit_once(':') else {
        return false;
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn router(listen: &str, acl: bool) -> Config {
        let mut cfg = Config::default();
        cfg.insert_json5("mode", "\"router\"").unwrap();
        cfg.insert_json5("listen/endpoints", listen).unwrap();
        cfg.insert_json5("access_control/enabled", &acl.to_string())
            .unwrap();
        cfg
    }

    #[test]
    fn only_a_router_open_beyond_loopback_without_the_acl_warns() {
        for quiet in [
            r#"["tcp/127.0.0.1:7447"]"#,
            r#"["tls/[::1]:7447", "tcp/localhost:1"]"#,
            r#"["tcp/127.0.0.2:7447#iface=lo"]"#,
        ] {
            assert_eq!(open_warning(&router(quiet, false)), None, "{quiet}");
        }
        let w = open_warning(&router(r#"["tcp/127.0.0.1:1", "tcp/0.0.0.0:7447"]"#, false));
        assert!(
            w.as_deref()
                .is_some_and(|w| w.starts_with("listening on tcp/0.0.0.0:7447 without")),
            "{w:?}"
        );
        assert!(open_warning(&router(r#"["tcp/[::]:7447"]"#, false)).is_some());
        assert!(open_warning(&router(r#"["tcp/10.0.0.5:7447"]"#, false)).is_some());
        assert_eq!(open_warning(&router(r#"["tcp/0.0.0.0:7447"]"#, true)), None);
        // Zenoh's own default for a router: every interface.
        assert!(open_warning(&Config::default()).is_some());
    }
}
