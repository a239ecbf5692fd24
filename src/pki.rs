//! One identity per role (DESIGN.md §5): `pushswarm certs` makes a lab's CA, a
//! certificate and key per role, the router's config (mutual TLS, an access-control list
//! by certificate common name, the payload bounds) and one client config per role.
//!
//! The access-control list is Zenoh's own (`access_control` in the router's config): a
//! session's certificate common name is its subject, and each role may put, reply and
//! declare liveliness only on its own keys, for any run name; everything else is denied.
//! Every lab session may subscribe, query and watch liveliness (the recorder and a
//! viewer do nothing else). Routers joined to each other (a robot host's router and the
//! lab PC's) relay every key, each enforcing the same list on its own clients: the
//! router's certificate is trusted with the whole run, so it belongs only on the hosts
//! that run a router.
//!
//! Certificates are made with rcgen (ECDSA P-256, the lab's CA signing every role's).
//! The CA's private key is not written: a lab that needs more robots makes a new PKI.

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The roles that are not robots, in the order they are written.
pub const ROLES: [&str; 6] = ["router", "coordinator", "simulator", "bridge", "recorder", "viewer"];

/// Every role of a lab of `robots` robots.
pub fn roles(robots: u32) -> Vec<String> {
    ROLES.iter().map(|r| r.to_string()).chain((0..robots).map(|i| format!("agent-{i}"))).collect()
}

/// `DIR/<role>.json5`: the Zenoh config a role (or a foreign Zenoh session with that
/// identity) loads.
pub fn config_path(dir: &Path, role: &str) -> PathBuf {
    dir.join(format!("{role}.json5"))
}

fn cert(dir: &Path, role: &str) -> PathBuf {
    dir.join("certs").join(format!("{role}.pem"))
}

fn key(dir: &Path, role: &str) -> PathBuf {
    dir.join("certs").join(format!("{role}.key"))
}

/// The TLS settings of `role`'s config with the certificates under `dir`, as
/// `(config key, path)`: what `--pki DIR` applies on top of the file.
pub fn tls_paths(dir: &Path, role: &str) -> Vec<(&'static str, PathBuf)> {
    let mut v = vec![("transport/link/tls/root_ca_certificate", dir.join("ca.pem"))];
    if role == "router" {
        v.push(("transport/link/tls/listen_certificate", cert(dir, role)));
        v.push(("transport/link/tls/listen_private_key", key(dir, role)));
    }
    v.push(("transport/link/tls/connect_certificate", cert(dir, role)));
    v.push(("transport/link/tls/connect_private_key", key(dir, role)));
    v
}

/// What `pushswarm certs` makes.
#[derive(Debug, Clone)]
pub struct CertsOptions {
    pub robots: u32,
    pub out: PathBuf,
    /// Names and addresses the routers are reached at (the lab PC's and every robot
    /// host's), besides localhost and 127.0.0.1.
    pub hosts: Vec<String>,
    /// Zenoh's link lease, s: how soon a silent link (a host cut off) is closed.
    pub lease_s: f64,
    /// Overwrite a folder that holds a PKI already.
    pub force: bool,
}

/// Makes the PKI; returns the files written.
pub fn generate(o: &CertsOptions) -> Result<Vec<PathBuf>, String> {
    if !(0.2..=600.0).contains(&o.lease_s) {
        return Err(format!("--lease-s must be in [0.2, 600] s, got {}", o.lease_s));
    }
    if o.robots == 0 || o.robots > protocol::scenario::schema::MAX_ROBOTS {
        return Err(format!("--robots must be in 1..={}", protocol::scenario::schema::MAX_ROBOTS));
    }
    if o.out.join("ca.pem").exists() && !o.force {
        return Err(format!("{} holds a PKI already (ca.pem); --force replaces it", o.out.display()));
    }
    std::fs::create_dir_all(o.out.join("certs")).map_err(|e| format!("cannot create {}: {e}", o.out.display()))?;
    let dir = o.out.canonicalize().map_err(|e| format!("{}: {e}", o.out.display()))?;
    let mut written = Vec::new();
    let mut write = |path: PathBuf, text: String, secret: bool| -> Result<(), String> {
        std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        #[cfg(unix)]
        if secret {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
        written.push(path);
        Ok(())
    };
    let err = |e: rcgen::Error| format!("certificate: {e}");
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(err)?;
    ca.distinguished_name.push(DnType::CommonName, "pushswarm lab CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca_key = KeyPair::generate().map_err(err)?;
    write(dir.join("ca.pem"), ca.self_signed(&ca_key).map_err(err)?.pem(), false)?;
    let issuer = Issuer::new(ca, ca_key);
    let mut names: Vec<String> = vec!["localhost".into(), "127.0.0.1".into()];
    names.extend(o.hosts.iter().filter(|h| !names.contains(h)).cloned().collect::<Vec<_>>());
    for role in roles(o.robots) {
        let router = role == "router";
        let mut p = CertificateParams::new(if router { names.clone() } else { Vec::new() }).map_err(err)?;
        p.distinguished_name.push(DnType::CommonName, role.as_str());
        p.is_ca = IsCa::NoCa;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = if router {
            vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth]
        } else {
            vec![ExtendedKeyUsagePurpose::ClientAuth]
        };
        let k = KeyPair::generate().map_err(err)?;
        write(cert(&dir, &role), p.signed_by(&k, &issuer).map_err(err)?.pem(), false)?;
        write(key(&dir, &role), k.serialize_pem(), true)?;
        let config =
            if router { router_config(&dir, o.robots, o.lease_s) } else { client_config(&dir, &role, o.lease_s) };
        let head = if router {
            "// The lab router's Zenoh config (pushswarm certs): mutual TLS, access control by the\n\
             // certificate's common name, payload bounds. Start it with\n\
             //   pushswarm router --pki DIR --listen tls/0.0.0.0:7447\n"
        } else {
            "// A lab role's Zenoh config (pushswarm certs): TLS to the lab router with this role's\n\
             // certificate. pushswarm roles load it with --pki DIR; a foreign Zenoh session\n\
             // loads this file to join with this identity.\n"
        };
        let text = serde_json::to_string_pretty(&config).map_err(|e| e.to_string())?;
        write(config_path(&dir, &role), format!("{head}{text}\n"), false)?;
    }
    Ok(written)
}

fn tls(dir: &Path, role: &str, lease_s: f64) -> Value {
    let mut tls = json!({ "enable_mtls": true });
    for (k, path) in tls_paths(dir, role) {
        let leaf = k.rsplit('/').next().unwrap_or(k);
        tls[leaf] = json!(path.display().to_string());
    }
    json!({ "link": { "tls": tls, "tx": { "lease": (lease_s * 1000.0).round() as u64, "keep_alive": 4 } } })
}

fn client_config(dir: &Path, role: &str, lease_s: f64) -> Value {
    json!({ "mode": "client", "transport": tls(dir, role, lease_s) })
}

/// A rule of the access-control list.
fn rule(id: &str, flows: &[&str], messages: &[&str], keys: &[String]) -> Value {
    json!({ "id": id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys })
}

fn keys(ks: &[&str]) -> Vec<String> {
    ks.iter().map(|k| format!("pushswarm/*/{k}")).collect()
}

/// The access-control list of a lab of `robots` robots ([`crate::pki`]).
pub fn access_control(robots: u32) -> Value {
    let ingress = ["ingress"];
    let mut rules = vec![
        rule(
            "read",
            &["ingress", "egress"],
            &["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"],
            &["pushswarm/**".to_string()],
        ),
        rule("deliver", &["egress"], &["put", "reply", "liveliness_token"], &["pushswarm/**".to_string()]),
        rule("world-put", &ingress, &["put"], &keys(&["frame", "sim_stats"])),
        rule("world-alive", &ingress, &["liveliness_token"], &keys(&["alive/simulator/*"])),
        rule(
            "coordinator-put",
            &ingress,
            &["put"],
            &keys(&["task", "density", "tick", "summary", "targets", "assign/*"]),
        ),
        rule("coordinator-serve", &ingress, &["declare_queryable", "reply"], &keys(&["scenario", "state"])),
        rule("coordinator-alive", &ingress, &["liveliness_token"], &keys(&["alive/coordinator/*"])),
        // Another router (a robot host's) relays its clients' messages and needs the
        // declarations of this one's, both ways: every message of the run's keys.
        rule(
            "relay",
            &["ingress", "egress"],
            &[
                "put",
                "delete",
                "reply",
                "query",
                "declare_subscriber",
                "declare_queryable",
                "liveliness_token",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            &["pushswarm/**".to_string()],
        ),
    ];
    let mut subjects = vec![
        json!({ "id": "lab" }),
        json!({ "id": "world", "cert_common_names": ["simulator", "bridge"] }),
        json!({ "id": "coordinator", "cert_common_names": ["coordinator"] }),
        json!({ "id": "router", "cert_common_names": ["router"] }),
    ];
    let mut policies = vec![
        json!({ "rules": ["read", "deliver"], "subjects": ["lab"] }),
        json!({ "rules": ["world-put", "world-alive"], "subjects": ["world"] }),
        json!({ "rules": ["coordinator-put", "coordinator-serve", "coordinator-alive"], "subjects": ["coordinator"] }),
        json!({ "rules": ["relay"], "subjects": ["router"] }),
    ];
    for i in 0..robots {
        let id = format!("agent-{i}");
        rules.push(rule(
            &format!("{id}-put"),
            &ingress,
            &["put"],
            &keys(&[&format!("robot/{i}/cmd"), &format!("robot/{i}/status")]),
        ));
        rules.push(rule(
            &format!("{id}-alive"),
            &ingress,
            &["liveliness_token"],
            &keys(&[&format!("alive/agent/{i}")]),
        ));
        subjects.push(json!({ "id": id, "cert_common_names": [id] }));
        policies.push(json!({ "rules": [format!("{id}-put"), format!("{id}-alive")], "subjects": [id] }));
    }
    json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies })
}

fn router_config(dir: &Path, robots: u32, lease_s: f64) -> Value {
    json!({
        "mode": "router",
        "transport": tls(dir, "router", lease_s),
        "access_control": access_control(robots),
        "low_pass_filter": crate::session::low_pass_filter(None),
        "qos": { "network": crate::session::no_blocking_egress() },
    })
}
