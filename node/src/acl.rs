//! The sim's router access control: one TLS client certificate per vehicle and
//! one for the operator, and a default-deny Zenoh ACL that lets each of them
//! touch only its own keys (`hhma-sim --print-acl`, docs/rehearsal.md "TLS and access control").
//!
//! Subjects are matched by certificate common name: a vehicle's is its id
//! (`uav`, `f0/usv`, `f0/uuv1`: Zenoh compares the name as a plain string, a
//! slash included), the operator's is [`OPERATOR`]. For a run, vehicle `v` may
//!
//! * publish (ingress `put`) its own actuators, link `tx` keys and handshake
//!   (`hello`); the UAV also `hcc/summary`;
//! * subscribe to (ingress `declare_subscriber`) and receive (egress `put`) its own
//!   sensors, link `rx` keys and handshake answer (`welcome`); the UAV also
//!   `hcc/override`;
//! * declare its own liveliness token and watch the sim's (`sim/alive`);
//!
//! and the operator may publish `hcc/override` and subscribe to `hcc/summary`.
//! Nothing else is allowed: no subject receives another vehicle's sensors, link
//! deliveries or commands, and only the operator can command the UAV.
//!
//! Every subject is also told (egress `declare_subscriber`) which subscribers
//! exist under the run: a Zenoh 1.x client sends a publication only to a router
//! that declared a matching subscriber (writer-side filtering; the HCC's matching
//! status reads the same declarations), and a declaration names a key expression,
//! never data. The sim's own session is the router's local one, which the ACL does
//! not filter (Zenoh applies it to remote transports only), so it needs no subject.

use crate::usage;
use anyhow::Result;
use hhma_links::{Key, Link, Run, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Certificate common name (and ACL subject) of the operator (`hhma hcc`).
pub const OPERATOR: &str = "hcc";

/// Direction of a message as the router sees it: from a client (`ingress`) or
/// to it (`egress`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Flow {
    Ingress,
    Egress,
}

/// The Zenoh ACL message kinds the rehearsal uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Message {
    Put,
    DeclareSubscriber,
    LivelinessToken,
    DeclareLivelinessSubscriber,
    LivelinessQuery,
}

/// One allow rule (the ACL denies by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rule {
    pub id: String,
    pub flows: Vec<Flow>,
    pub messages: Vec<Message>,
    pub permission: String,
    pub key_exprs: Vec<String>,
}

/// The clients holding one certificate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    pub id: String,
    pub cert_common_names: Vec<String>,
}

/// The rules of one subject.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    pub id: String,
    pub rules: Vec<String>,
    pub subjects: Vec<String>,
}

/// Zenoh's `access_control` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccessControl {
    pub enabled: bool,
    pub default_permission: String,
    pub rules: Vec<Rule>,
    pub subjects: Vec<Subject>,
    pub policies: Vec<Policy>,
}

impl AccessControl {
    /// Whether a client presenting common name `cn` may send (`Ingress`) or be
    /// sent (`Egress`) `message` on `key` (a key expression): some rule of its
    /// subjects includes `key`, as the router decides with default deny.
    pub fn allows(&self, cn: &str, flow: Flow, message: Message, key: &str) -> bool {
        use zenoh::key_expr::keyexpr;
        let Ok(key) = keyexpr::new(key) else {
            return false;
        };
        let subjects: Vec<&str> = self
            .subjects
            .iter()
            .filter(|s| s.cert_common_names.iter().any(|n| n == cn))
            .map(|s| s.id.as_str())
            .collect();
        self.policies
            .iter()
            .filter(|p| p.subjects.iter().any(|s| subjects.contains(&s.as_str())))
            .flat_map(|p| &p.rules)
            .filter_map(|id| self.rules.iter().find(|r| &r.id == id))
            .filter(|r| r.permission == "allow" && r.flows.contains(&flow))
            .filter(|r| r.messages.contains(&message))
            .any(|r| {
                r.key_exprs
                    .iter()
                    .any(|k| keyexpr::new(k.as_str()).is_ok_and(|k| k.includes(key)))
            })
    }
}

/// Every vehicle of the scenario, in the sim's processing order: the UAV, then
/// per formation its USV and UUVs.
pub fn vehicles(sc: &Scenario) -> Vec<VehicleId> {
    let mut v = vec![VehicleId::Uav];
    for f in 0..sc.formations.len() as u8 {
        v.push(VehicleId::Usv { f });
        v.extend((1..=UUVS_PER_FORMATION as u8).map(|i| VehicleId::Uuv { f, i }));
    }
    v
}

fn rule(id: String, flow: Flow, messages: &[Message], keys: &[Key], run: &Run) -> Rule {
    exprs(
        id,
        flow,
        messages,
        keys.iter().map(|k| k.to_keyexpr(run)).collect(),
    )
}

fn exprs(id: String, flow: Flow, messages: &[Message], key_exprs: Vec<String>) -> Rule {
    Rule {
        id,
        flows: vec![flow],
        messages: messages.to_vec(),
        permission: "allow".into(),
        key_exprs,
    }
}

/// `<vehicle>/hello` (agent → sim) and `<vehicle>/welcome` (sim → agent), the
/// handshake binding an agent process to its vehicle: spelled out here so this
/// module builds with or without the handshake's `Key` variants.
fn handshake(run: &Run, v: VehicleId) -> [String; 2] {
    let p = run.prefix();
    [format!("{p}/{v}/hello"), format!("{p}/{v}/welcome")]
}

/// The default-deny ACL of `run` for the vehicles of `sc` and the operator.
pub fn access_control(sc: &Scenario, run: &Run) -> AccessControl {
    use Flow::{Egress, Ingress};
    use Message::*;
    let watch_sim = "the sim's liveliness".to_string();
    let sim_token = "the sim's token".to_string();
    let declarations = "subscriber declarations".to_string();
    let mut rules = vec![
        rule(
            watch_sim.clone(),
            Ingress,
            &[DeclareLivelinessSubscriber, LivelinessQuery],
            &[Key::SimAlive],
            run,
        ),
        rule(
            sim_token.clone(),
            Egress,
            &[LivelinessToken],
            &[Key::SimAlive],
            run,
        ),
        exprs(
            declarations.clone(),
            Egress,
            &[DeclareSubscriber],
            vec![run.all()],
        ),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    let mut grant = |name: String, own: Vec<Rule>, shared: &[&String]| {
        let mut ids: Vec<String> = own.iter().map(|r| r.id.clone()).collect();
        ids.extend(shared.iter().map(|s| s.to_string()));
        rules.extend(own);
        subjects.push(Subject {
            id: name.clone(),
            cert_common_names: vec![name.clone()],
        });
        policies.push(Policy {
            id: name.clone(),
            rules: ids,
            subjects: vec![name],
        });
    };
    for v in vehicles(sc) {
        let mut sends = vec![
            Key::Actuators(v),
            Key::LinkTx {
                link: Link::Acoustic,
                src: v,
            },
            Key::LinkTx {
                link: Link::Rf,
                src: v,
            },
        ];
        let mut gets = vec![
            Key::Sensors(v),
            Key::LinkRx {
                link: Link::Acoustic,
                dst: v,
            },
            Key::LinkRx {
                link: Link::Rf,
                dst: v,
            },
        ];
        if v == VehicleId::Uav {
            sends.push(Key::HccSummary);
            gets.push(Key::HccOverride);
        }
        let [hello, welcome] = handshake(run, v);
        let mut sends: Vec<String> = sends.iter().map(|k| k.to_keyexpr(run)).collect();
        sends.push(hello);
        let mut gets: Vec<String> = gets.iter().map(|k| k.to_keyexpr(run)).collect();
        gets.push(welcome);
        let own = vec![
            exprs(format!("{v} publishes"), Ingress, &[Put], sends),
            exprs(
                format!("{v} subscribes"),
                Ingress,
                &[DeclareSubscriber],
                gets.clone(),
            ),
            exprs(format!("{v} receives"), Egress, &[Put], gets),
            rule(
                format!("{v} is alive"),
                Ingress,
                &[LivelinessToken],
                &[Key::Alive(v)],
                run,
            ),
        ];
        grant(v.to_string(), own, &[&watch_sim, &sim_token, &declarations]);
    }
    let op = OPERATOR;
    let own = vec![
        rule(
            format!("{op} publishes"),
            Ingress,
            &[Put],
            &[Key::HccOverride],
            run,
        ),
        rule(
            format!("{op} subscribes"),
            Ingress,
            &[DeclareSubscriber],
            &[Key::HccSummary],
            run,
        ),
        rule(
            format!("{op} receives"),
            Egress,
            &[Put],
            &[Key::HccSummary],
            run,
        ),
    ];
    grant(op.to_string(), own, &[&declarations]);
    AccessControl {
        enabled: true,
        default_permission: "deny".into(),
        rules,
        subjects,
        policies,
    }
}

/// Indents every line of `text` but the first by `n` spaces.
fn indent(text: &str, n: usize) -> String {
    text.replace('\n', &format!("\n{}", " ".repeat(n)))
}

/// The complete router configuration of the sim (JSON5): mutual TLS with the
/// certificates of `scripts/tls-certs.sh` and [`access_control`]. `config` is
/// the scenario file as given on the command line, for the header.
pub fn router_config(sc: &Scenario, run: &Run, config: &str) -> String {
    let acl = serde_json::to_string_pretty(&access_control(sc, run)).expect("plain data");
    let names: Vec<String> = vehicles(sc).iter().map(|v| v.to_string()).collect();
    format!(
        r#"// GENERATED by `hhma-sim --print-acl --config {config} --run {run}`: do not
// edit, regenerate (docs/rehearsal.md "TLS and access control"). The sim's
// Zenoh router with mutual TLS and default-deny access control for run
// `{run}`: each vehicle ({names}) and the operator ({OPERATOR}) is known
// by the common name of its client certificate (scripts/tls-certs.sh) and
// may publish and subscribe only its own keys (node/src/acl.rs). A client
// without a certificate signed by the CA is refused by TLS; one with an
// unknown name may connect but is denied everything.
//
//   hhma-sim --zenoh-config THIS_FILE --listen tls/0.0.0.0:7447 --run {run} --config {config} …
//
// Paths are relative to the directory the node starts in (the repository root).
{{
  mode: "router",
  listen: {{ endpoints: ["tls/0.0.0.0:7447"] }},
  // Explicit endpoints only: no multicast discovery on a shared network.
  scouting: {{ multicast: {{ enabled: false }} }},
  transport: {{
    link: {{
      tls: {{
        listen_certificate: "configs/zenoh/certs/sim-cert.pem",
        listen_private_key: "configs/zenoh/certs/sim-key.pem",
        // The CA that signed the vehicles' and the operator's certificates.
        root_ca_certificate: "configs/zenoh/certs/ca.pem",
        enable_mtls: true,
      }},
    }},
  }},
  access_control: {acl},
}}
"#,
        names = names.join(", "),
        acl = indent(&acl, 2),
    )
}

/// `hhma-sim --print-acl` (the router configuration) or `--print-vehicles` (one
/// vehicle id a line) for the scenario file `config` and run `run`.
pub fn print(config: &Path, run: &str, acl: bool) -> Result<()> {
    let sc = Scenario::from_file(config).map_err(usage)?;
    let run = Run::new(run).map_err(usage)?;
    if acl {
        print!(
            "{}",
            router_config(&sc, &run, &config.display().to_string())
        );
    } else {
        for v in vehicles(&sc) {
            println!("{v}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use Flow::{Egress, Ingress};
    use Message::*;

    fn repo(path: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
    }

    fn scenario(name: &str) -> Scenario {
        Scenario::from_file(&repo(name)).unwrap()
    }

    fn run() -> Run {
        Run::new("r1").unwrap()
    }

    /// Every concrete key of the run for `ids`, and some wildcards.
    fn keys(ids: &[VehicleId]) -> Vec<String> {
        let r = run();
        let mut k: Vec<Key> = vec![Key::SimAlive, Key::HccSummary, Key::HccOverride];
        for &v in ids {
            k.extend([Key::Sensors(v), Key::Actuators(v), Key::Alive(v)]);
            for link in [Link::Acoustic, Link::Rf] {
                k.push(Key::LinkTx { link, src: v });
                k.push(Key::LinkRx { link, dst: v });
            }
        }
        let mut s: Vec<String> = k.iter().map(|k| k.to_keyexpr(&r)).collect();
        s.extend(ids.iter().flat_map(|&v| handshake(&r, v)));
        s.extend([
            r.all(),
            r.actuators_all(),
            r.alive_all(),
            r.hcc_all(),
            r.link_tx_all(Link::Rf),
            r.link_rx_all(Link::Acoustic),
            "hhma/r1/*/sensors".into(),
            "hhma/r1/f0/**".into(),
            "hhma/**".into(),
            "**".into(),
            "hhma/r2/f0/uuv1/actuators".into(),
        ]);
        s
    }

    const MESSAGES: [Message; 5] = [
        Put,
        DeclareSubscriber,
        LivelinessToken,
        DeclareLivelinessSubscriber,
        LivelinessQuery,
    ];

    /// The intended policy, written out independently of the renderer.
    fn expected(cn: &str, flow: Flow, m: Message, key: &str) -> bool {
        let r = run();
        let p = r.prefix();
        if flow == Egress && m == DeclareSubscriber {
            // Told of any subscriber of the run (no data).
            return key.starts_with(&format!("{p}/")) || key == r.all();
        }
        if cn == OPERATOR {
            let k = |x: Key| x.to_keyexpr(&r);
            return match (flow, m) {
                (Ingress, Put) => key == k(Key::HccOverride),
                (Ingress, DeclareSubscriber) | (Egress, Put) => key == k(Key::HccSummary),
                _ => false,
            };
        }
        let Ok(v) = cn.parse::<VehicleId>() else {
            return false;
        };
        // The vehicle's own `leaf` key or its own link key in direction `dir`.
        let own = |leaves: &[&str], dir: &str| {
            leaves.iter().any(|l| key == format!("{p}/{v}/{l}"))
                || ["acoustic", "rf"]
                    .iter()
                    .any(|link| key == format!("{p}/link/{link}/{dir}/{v}"))
        };
        let uav = v == VehicleId::Uav;
        match (flow, m) {
            (Ingress, Put) => {
                own(&["actuators", "hello"], "tx") || (uav && key == format!("{p}/hcc/summary"))
            }
            (Ingress, DeclareSubscriber) | (Egress, Put) => {
                own(&["sensors", "welcome"], "rx") || (uav && key == format!("{p}/hcc/override"))
            }
            (Ingress, LivelinessToken) => key == format!("{p}/{v}/alive"),
            (Ingress, DeclareLivelinessSubscriber | LivelinessQuery)
            | (Egress, LivelinessToken) => key == format!("{p}/sim/alive"),
            _ => false,
        }
    }

    #[test]
    fn every_subject_gets_exactly_the_intended_permissions() {
        for file in ["configs/paper.toml", "configs/two-formations.toml"] {
            let sc = scenario(file);
            let ids = vehicles(&sc);
            let acl = access_control(&sc, &run());
            assert!(acl.enabled);
            assert_eq!(acl.default_permission, "deny");
            let mut names: Vec<String> = ids.iter().map(|v| v.to_string()).collect();
            names.push(OPERATOR.into());
            // Unknown names and other formations' ids get nothing.
            let mut probes = names.clone();
            probes.extend(["hhma-agent", "f9/uuv1", "sim", ""].map(String::from));
            let mut allowed = 0;
            for cn in &probes {
                for key in keys(&[&ids[..], &[VehicleId::Uuv { f: 9, i: 1 }]].concat()) {
                    for flow in [Ingress, Egress] {
                        for m in MESSAGES {
                            let want = names.contains(cn) && expected(cn, flow, m, &key);
                            assert_eq!(
                                acl.allows(cn, flow, m, &key),
                                want,
                                "{file}: {cn} {flow:?} {m:?} {key}"
                            );
                            allowed += usize::from(want);
                        }
                    }
                }
            }
            assert!(allowed > 10 * names.len(), "{allowed}");
        }
    }

    #[test]
    fn no_one_but_the_vehicle_gets_its_true_state_and_only_the_operator_commands() {
        let sc = scenario("configs/two-formations.toml");
        let r = run();
        let acl = access_control(&sc, &r);
        let ids = vehicles(&sc);
        let mut names: Vec<String> = ids.iter().map(|v| v.to_string()).collect();
        names.push(OPERATOR.into());
        for &v in &ids {
            for cn in names.iter().filter(|n| **n != v.to_string()) {
                for key in [
                    Key::Sensors(v),
                    Key::LinkRx {
                        link: Link::Acoustic,
                        dst: v,
                    },
                ] {
                    let key = key.to_keyexpr(&r);
                    assert!(!acl.allows(cn, Egress, Put, &key), "{cn} gets {key}");
                    assert!(
                        !acl.allows(cn, Ingress, DeclareSubscriber, &key),
                        "{cn} {key}"
                    );
                }
                let key = Key::Actuators(v).to_keyexpr(&r);
                assert!(!acl.allows(cn, Ingress, Put, &key), "{cn} commands {key}");
            }
        }
        let over = Key::HccOverride.to_keyexpr(&r);
        let senders: Vec<&String> = names
            .iter()
            .filter(|n| acl.allows(n, Ingress, Put, &over))
            .collect();
        assert_eq!(senders, [OPERATOR]);
        let summary = Key::HccSummary.to_keyexpr(&r);
        let readers: Vec<&String> = names
            .iter()
            .filter(|n| acl.allows(n, Egress, Put, &summary))
            .collect();
        assert_eq!(readers, [OPERATOR]);
    }

    #[test]
    fn vehicles_are_listed_in_the_sims_order() {
        let ids = |file| -> Vec<String> {
            vehicles(&scenario(file))
                .iter()
                .map(|v| v.to_string())
                .collect()
        };
        assert_eq!(
            ids("configs/paper.toml"),
            ["uav", "f0/usv", "f0/uuv1", "f0/uuv2", "f0/uuv3"]
        );
        let two = ids("configs/two-formations.toml");
        assert_eq!(two.len(), 9);
        assert_eq!(two[5..], ["f1/usv", "f1/uuv1", "f1/uuv2", "f1/uuv3"]);
    }

    #[test]
    fn the_router_config_is_one_zenoh_accepts() {
        let sc = scenario("configs/two-formations.toml");
        let text = router_config(&sc, &run(), "configs/two-formations.toml");
        let cfg = zenoh::Config::from_json5(&text).unwrap();
        let acl = cfg.get_json("access_control").unwrap();
        let back: AccessControl = serde_json::from_str(&acl).unwrap();
        assert_eq!(back, access_control(&sc, &run()));
        assert!(cfg.get_json("mode").unwrap().contains("router"));
    }

    #[test]
    fn the_shipped_router_config_is_the_generated_one() {
        let shipped = std::fs::read_to_string(repo("configs/zenoh/router-acl.json5")).unwrap();
        let sc = scenario("configs/paper.toml");
        assert!(
            shipped == router_config(&sc, &run(), "configs/paper.toml"),
            "configs/zenoh/router-acl.json5 is stale: regenerate it with \
             hhma-sim --print-acl --config configs/paper.toml --run r1"
        );
    }
}
