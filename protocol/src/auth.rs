//! A run's key (DESIGN.md §5, defence in depth without a PKI): a secret the launcher
//! hands to the roles it starts (`PUSHSWARM_RUN_KEY`, never on the bus). Every message a
//! role publishes carries a tag, HMAC-SHA256 over its key expression and payload
//! truncated to [`TAG_LEN`] bytes, as its Zenoh attachment; a role of a keyed run acts
//! only on messages whose tag checks. A stranger on the network reads the messages but
//! cannot make one that a role accepts: a forged summary, frame or command is dropped
//! and counted. Replays of a real message on its own key are old ticks, which the
//! lockstep and the sequence windows already refuse.
//!
//! The MAC is the RustCrypto `hmac` and `sha2` crates'; nothing here is hand-made
//! cryptography.

use hmac::{Hmac, Mac};
use sha2::Sha256;

/// Bytes of a tag (128 bits, as in HMAC-SHA-256-128 of RFC 4868).
pub const TAG_LEN: usize = 16;

/// The environment variable that carries a run's key to its role processes, as 64 hex
/// digits.
pub const ENV: &str = "PUSHSWARM_RUN_KEY";

/// A run's secret, with its HMAC keyed once (each tag then clones the keyed state
/// instead of hashing the key again).
#[derive(Clone)]
pub struct RunKey([u8; 32], Hmac<Sha256>);

impl PartialEq for RunKey {
    fn eq(&self, other: &Self) -> bool {
        self.0 == other.0
    }
}

impl Eq for RunKey {}

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKey(..)")
    }
}

impl RunKey {
    /// A fresh key from the operating system's random source.
    pub fn generate() -> Self {
        use rand::RngCore;
        let mut k = [0u8; 32];
        rand::rngs::OsRng.fill_bytes(&mut k);
        Self::of(k)
    }

    fn of(k: [u8; 32]) -> Self {
        Self(k, <Hmac<Sha256> as Mac>::new_from_slice(&k).expect("HMAC takes a key of any length"))
    }

    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    pub fn from_hex(s: &str) -> Result<Self, String> {
        let s = s.trim();
        if s.len() != 64 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("a run key is 64 hex digits, got {} characters", s.len()));
        }
        let mut k = [0u8; 32];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).map_err(|e| e.to_string())?;
        }
        Ok(Self::of(k))
    }

    /// The key in [`ENV`], if it is set; an error if it is set but not a key.
    pub fn from_env() -> Result<Option<Self>, String> {
        match std::env::var(ENV) {
            Ok(v) => Self::from_hex(&v).map(Some).map_err(|e| format!("{ENV}: {e}")),
            Err(_) => Ok(None),
        }
    }

    fn mac(&self, key: &str, payload: &[u8]) -> Hmac<Sha256> {
        let mut m = self.1.clone();
        // The key expression's length first, so that no split of key and payload collides.
        m.update(&(key.len() as u64).to_le_bytes());
        m.update(key.as_bytes());
        m.update(payload);
        m
    }

    /// The tag of `payload` on `key`.
    pub fn tag(&self, key: &str, payload: &[u8]) -> [u8; TAG_LEN] {
        let full = self.mac(key, payload).finalize().into_bytes();
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    /// Whether `tag` is the tag of `payload` on `key` (in constant time).
    pub fn verify(&self, key: &str, payload: &[u8], tag: &[u8]) -> bool {
        tag.len() == TAG_LEN && self.mac(key, payload).verify_truncated_left(tag).is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tag_checks_only_for_its_key_payload_and_run() {
        let k = RunKey::generate();
        let t = k.tag("pushswarm/r/summary", b"{}");
        assert!(k.verify("pushswarm/r/summary", b"{}", &t));
        assert!(!k.verify("pushswarm/r/summary", b"{ }", &t), "another payload");
        assert!(!k.verify("pushswarm/r/frame", b"{}", &t), "another key");
        assert!(!k.verify("pushswarm/r/summary", b"{}", &t[..8]), "a short tag");
        assert!(!RunKey::generate().verify("pushswarm/r/summary", b"{}", &t), "another run's key");
        let back = RunKey::from_hex(&k.to_hex()).unwrap();
        assert_eq!(back, k);
        assert!(RunKey::from_hex("abc").is_err());
        assert!(!format!("{k:?}").contains(&k.to_hex()[..8]), "Debug does not print the secret");
    }
}
