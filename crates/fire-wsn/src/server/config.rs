//! The server's configuration: the file (TOML), the sites, the gateways' identities, the
//! client tokens, the floor plan.
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use subtle::ConstantTimeEq;

use crate::Error;
use crate::clock::Clock;
use crate::detect::EngineConfig;
use crate::proto::Role;
pub use crate::proto::valid_site;
use crate::store::Faults;

/// Whether two secrets are equal, in time independent of where they differ.
pub(crate) fn same_secret(a: &str, b: &str) -> bool {
    bool::from(a.as_bytes().ct_eq(b.as_bytes()))
}

/// The role tokens. A role without a token cannot connect. The gateway token is shared by
/// every gateway that has no identity of its own ([`GatewayIdentity`]): such a gateway may
/// use any name not configured, and binds each node to itself the first time it reports it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tokens {
    /// Gateways' token.
    pub gateway: Option<String>,
    /// Operators' token.
    pub operator: Option<String>,
    /// Viewers' token.
    pub viewer: Option<String>,
}

impl Tokens {
    /// The role of `token` (empty tokens match nothing).
    pub fn role(&self, token: &str) -> Option<Role> {
        let is = |t: &Option<String>| {
            t.as_deref()
                .is_some_and(|t| !t.is_empty() && same_secret(t, token))
        };
        if is(&self.gateway) {
            Some(Role::Gateway)
        } else if is(&self.operator) {
            Some(Role::Operator)
        } else if is(&self.viewer) {
            Some(Role::Viewer)
        } else {
            None
        }
    }

    fn validated(self, identities: usize) -> Result<Self, Error> {
        let all = [&self.gateway, &self.operator, &self.viewer];
        if identities == 0 && all.iter().all(|t| t.is_none()) {
            return Err(Error::Inconsistent(
                "no tokens and no gateways: give a gateway identity or token (and an operator \
                 token to command)",
            ));
        }
        let given: Vec<&String> = all.iter().filter_map(|t| t.as_ref()).collect();
        if given.iter().any(|t| t.is_empty()) {
            return Err(Error::Secret {
                owner: "a role's token".into(),
                reason: "empty".into(),
            });
        }
        for (i, a) in given.iter().enumerate() {
            if given[..i].contains(a) {
                return Err(Error::Secret {
                    owner: "two roles".into(),
                    reason: "share a token: each role needs its own".into(),
                });
            }
        }
        Ok(self)
    }
}

/// A site besides the server's own (`[[site]]` tables): one that gateways may report over
/// MQTT or TCP. A site that is not configured is never opened.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteEntry {
    /// Its name (1-64 of `A-Z a-z 0-9 _ -`).
    pub name: String,
}

/// A gateway's identity (`[[gateway]]` tables): its own secret, bound to one name and one
/// site, and the nodes it may speak for.
#[derive(Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayIdentity {
    /// The gateway's name (1-64 of `A-Z a-z 0-9 _ -`).
    pub name: String,
    /// Its site (default: the server's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<String>,
    /// Its secret, in the file (then the file must not be readable by others).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secret: Option<String>,
    /// The environment variable that holds its secret.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secret_env: Option<String>,
    /// The node addresses it may report and command (default: none listed; then each node is
    /// bound to the first gateway that reports it, and readings for it from any other gateway
    /// are refused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nodes: Option<Vec<u16>>,
}

impl std::fmt::Debug for GatewayIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GatewayIdentity")
            .field("name", &self.name)
            .field("site", &self.site)
            .field("secret", &self.secret.as_ref().map(|_| "…"))
            .field("secret_env", &self.secret_env)
            .field("nodes", &self.nodes)
            .finish()
    }
}

/// The `[server]` table: where it listens and stores, and its TLS (command-line flags
/// override each).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerSection {
    /// The TCP listener's address.
    pub listen: Option<String>,
    /// The dashboard's address.
    pub http: Option<String>,
    /// The own site's database file.
    pub db: Option<PathBuf>,
    /// The own site's name.
    pub site: Option<String>,
    /// The TLS certificate chain (PEM).
    pub tls_cert: Option<PathBuf>,
    /// The TLS private key (PEM).
    pub tls_key: Option<PathBuf>,
    /// Plain TCP instead of TLS (for a trusted network only).
    pub plaintext: bool,
}

/// The server's configuration file (TOML): listeners, detection, supervision, mural zones,
/// sites, gateways, tokens, plan.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FileConfig {
    /// Listeners, database, TLS.
    pub server: ServerSection,
    /// Detection and supervision.
    pub engine: EngineConfig,
    /// Tokens (command-line flags override them).
    pub tokens: Tokens,
    /// Floor-plan positions for the dashboard (`[[plan]]` tables).
    pub plan: Vec<PlanNode>,
    /// Sites besides the own one (`[[site]]` tables).
    pub site: Vec<SiteEntry>,
    /// Gateways' identities (`[[gateway]]` tables).
    pub gateway: Vec<GatewayIdentity>,
    /// People (`[[user]]` tables).
    pub user: Vec<super::users::User>,
}

/// A node's place on a site's floor plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanNode {
    /// The site (default: the server's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<String>,
    /// Address.
    pub node: u16,
    /// Name shown (default: none).
    #[serde(default)]
    pub name: String,
    /// Position east, metres.
    pub x: f64,
    /// Position north, metres.
    pub y: f64,
}

impl FileConfig {
    /// Reads a TOML file; refuses one that holds secrets (tokens, gateway secrets) and is
    /// readable by other users.
    pub fn from_path(path: &std::path::Path) -> Result<Self, Error> {
        let s = std::fs::read_to_string(path).map_err(Error::io(path.display().to_string()))?;
        let c: Self = toml::from_str(&s).map_err(|e| Error::File {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let t = &c.tokens;
        let secrets = [&t.gateway, &t.operator, &t.viewer]
            .iter()
            .any(|x| x.is_some())
            || c.gateway.iter().any(|g| g.secret.is_some())
            || !c.user.is_empty();
        if secrets {
            check_private(path)?;
        }
        Ok(c)
    }
}

/// Refuses a file that others may read (its mode has group or world bits).
#[cfg(unix)]
fn check_private(path: &std::path::Path) -> Result<(), Error> {
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(path)
        .map_err(Error::io(path.display().to_string()))?
        .permissions()
        .mode();
    if mode & 0o077 != 0 {
        return Err(Error::Secret {
            owner: path.display().to_string(),
            reason: format!(
                "holds secrets but its mode is {:o}: make it readable by its owner only \
                 (chmod 600), or take the secrets from the environment",
                mode & 0o777
            ),
        });
    }
    Ok(())
}

#[cfg(not(unix))]
fn check_private(_: &std::path::Path) -> Result<(), Error> {
    Ok(())
}

/// A gateway's resolved identity: its site, its secret, the nodes it may speak for.
#[derive(Clone)]
pub(crate) struct Gateway {
    pub(crate) site: String,
    secret: String,
    pub(crate) nodes: Option<BTreeSet<u16>>,
}

/// Who may connect: the gateways' identities by name, the tokens, the sites. Only
/// [`Credentials::new`] makes one, so every secret in it is non-empty and unique, every
/// gateway's site is configured, and no node is provisioned to two gateways of a site.
#[derive(Clone)]
pub(crate) struct Credentials {
    pub(crate) tokens: Tokens,
    gateways: BTreeMap<String, Gateway>,
}

/// Why a gateway's hello was refused.
pub(crate) const UNKNOWN_GATEWAY: &str = "unknown gateway or wrong secret";

impl Credentials {
    /// Validates the tokens and resolves each identity's secret (from the file or the
    /// environment) against the allowed sites.
    pub(crate) fn new(
        tokens: Tokens,
        identities: &[GatewayIdentity],
        own_site: &str,
        sites: &BTreeSet<String>,
    ) -> Result<Self, Error> {
        let tokens = tokens.validated(identities.len())?;
        let mut gateways = BTreeMap::new();
        let mut provisioned: BTreeMap<(String, u16), String> = BTreeMap::new();
        for g in identities {
            let name = &g.name;
            if !valid_site(name) {
                return Err(Error::InvalidName {
                    what: "gateway",
                    name: name.clone(),
                    rule: crate::NAME_RULE,
                });
            }
            let site = g.site.clone().unwrap_or_else(|| own_site.to_string());
            if !sites.contains(&site) {
                return Err(Error::Unknown {
                    what: "configured site (add a [[site]])",
                    name: site,
                    by: format!("gateway `{name}`"),
                });
            }
            let owner = || format!("gateway `{name}`");
            let secret = match (&g.secret, &g.secret_env) {
                (Some(s), None) => s.clone(),
                (None, Some(v)) => std::env::var(v).map_err(|_| Error::Secret {
                    owner: owner(),
                    reason: format!("environment variable `{v}` (secret_env) is not set"),
                })?,
                _ => {
                    return Err(Error::Secret {
                        owner: owner(),
                        reason: "give exactly one of `secret` and `secret_env`".into(),
                    });
                }
            };
            if secret.len() < 16 {
                return Err(Error::Secret {
                    owner: owner(),
                    reason: format!("its secret has {} bytes; use at least 16", secret.len()),
                });
            }
            let clash = gateways
                .values()
                .any(|o: &Gateway| same_secret(&o.secret, &secret))
                || [&tokens.gateway, &tokens.operator, &tokens.viewer]
                    .iter()
                    .any(|t| t.as_deref().is_some_and(|t| same_secret(t, &secret)));
            if clash {
                return Err(Error::Secret {
                    owner: owner(),
                    reason: "its secret is used elsewhere: each gateway needs its own".into(),
                });
            }
            let nodes: Option<BTreeSet<u16>> =
                g.nodes.as_ref().map(|n| n.iter().copied().collect());
            for &n in nodes.iter().flatten() {
                if let Some(other) = provisioned.insert((site.clone(), n), name.clone()) {
                    return Err(Error::Duplicate {
                        what: "node",
                        name: format!("{n} of site `{site}`"),
                        detail: format!(": provisioned to both `{other}` and `{name}`"),
                    });
                }
            }
            let gw = Gateway {
                site,
                secret,
                nodes,
            };
            if gateways.insert(name.clone(), gw).is_some() {
                return Err(Error::Duplicate {
                    what: "gateway",
                    name: name.clone(),
                    detail: String::new(),
                });
            }
        }
        Ok(Self { tokens, gateways })
    }

    /// Who a client token is: an operator or viewer token (a gateway token is not a client).
    pub(crate) fn client(&self, token: &str) -> Option<super::users::Who> {
        match self.tokens.role(token) {
            Some(r @ (Role::Operator | Role::Viewer)) => Some(super::users::Who::Token(r)),
            _ => None,
        }
    }

    /// The site a gateway called `name` presenting `secret` reports to: its identity's, or
    /// (for a name with no identity and the shared token) `own_site`; `None` for an unknown
    /// name or a wrong secret alike (answered as [`UNKNOWN_GATEWAY`]: the two are not told
    /// apart).
    pub(crate) fn gateway(&self, name: &str, secret: &str, own_site: &str) -> Option<String> {
        match self.gateways.get(name) {
            Some(g) if same_secret(&g.secret, secret) => Some(g.site.clone()),
            Some(_) => None,
            None if self.tokens.role(secret) == Some(Role::Gateway) && valid_site(name) => {
                Some(own_site.to_string())
            }
            None => None,
        }
    }

    /// Whether a gateway called `name` may report to `site` over the broker (whose ACL
    /// authenticated it): one configured there, or any name when the site has no configured
    /// gateway and a shared gateway token exists.
    #[cfg_attr(not(feature = "mqtt"), allow(dead_code))] // read by the MQTT subscriber
    pub(crate) fn broker_gateway(&self, site: &str, name: &str) -> bool {
        match self.gateways.get(name) {
            Some(g) => g.site == site,
            None => {
                self.tokens.gateway.is_some() && !self.gateways.values().any(|g| g.site == site)
            }
        }
    }

    /// The secret a gateway called `name` signs with: its identity's, or the shared gateway
    /// token for a name without one.
    pub(crate) fn secret_of(&self, name: &str) -> Option<&str> {
        match self.gateways.get(name) {
            Some(g) => Some(&g.secret),
            None => self.tokens.gateway.as_deref(),
        }
    }

    /// The provisioned node lists of `site`'s gateways.
    pub(crate) fn provisioned(&self, site: &str) -> BTreeMap<String, BTreeSet<u16>> {
        self.gateways
            .iter()
            .filter(|(_, g)| g.site == site)
            .filter_map(|(n, g)| g.nodes.clone().map(|nodes| (n.clone(), nodes)))
            .collect()
    }
}

/// What a server needs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Listen address (`127.0.0.1:0` for any free port).
    pub listen: String,
    /// Database file.
    pub db: PathBuf,
    /// Detection and supervision.
    pub engine: EngineConfig,
    /// Tokens.
    pub tokens: Tokens,
    /// The clock (events and supervision).
    pub clock: Clock,
    /// How long a client waits for a gateway to execute a command, real seconds (10).
    pub command_timeout_s: f64,
    /// The server's own site, the one its TCP listener serves (default `site`).
    pub site: String,
    /// Where the web dashboard listens (default: no dashboard).
    pub http: Option<String>,
    /// The MQTT broker to take sites from (default: none).
    #[cfg(feature = "mqtt")]
    pub mqtt: Option<crate::mqtt::MqttConfig>,
    /// Floor-plan positions (default: none; the dashboard then lists nodes only).
    pub plan: Vec<PlanNode>,
    /// Sites besides the own one that gateways may report to (default: none).
    pub sites: Vec<String>,
    /// Gateways with identities of their own (default: none).
    pub gateways: Vec<GatewayIdentity>,
    /// Commits to fail, for fault-injection tests (default: none).
    pub faults: Faults,
    /// TLS on the TCP listener (default: none).
    pub tls: Option<crate::tls::TlsFiles>,
    /// People with passwords and roles per site (default: none).
    pub users: Vec<super::users::User>,
    /// Serve plain TCP without TLS (default: false; then [`ServerConfig::tls`] is required).
    /// For tests and a trusted network only: secrets then cross it in the clear.
    pub plaintext: bool,
}

impl ServerConfig {
    /// A configuration with defaults: improved detection, 180 s supervision, system clock, no
    /// TLS and not plaintext either (set one of [`ServerConfig::tls`] and
    /// [`ServerConfig::plaintext`]).
    pub fn new(listen: impl Into<String>, db: impl Into<PathBuf>, tokens: Tokens) -> Self {
        Self {
            listen: listen.into(),
            db: db.into(),
            engine: EngineConfig::default(),
            tokens,
            clock: Clock::system(),
            command_timeout_s: 10.0,
            site: "site".into(),
            http: None,
            #[cfg(feature = "mqtt")]
            mqtt: None,
            plan: Vec::new(),
            sites: Vec::new(),
            gateways: Vec::new(),
            faults: Faults::default(),
            tls: None,
            plaintext: false,
            users: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::Method;

    #[test]
    fn the_documented_configuration_parses_and_unknown_keys_do_not() {
        let text = r#"
[engine]
supervision_s = 120.0
gateway_timeout_s = 60.0
low_battery_pct = 15
mural_nodes = [1, 2, 3]
[engine.detection]
method = "improved"
confirm = 3
[tokens]
gateway = "g"
operator = "o"
"#;
        let c: FileConfig = toml::from_str(text).unwrap();
        assert_eq!(c.engine.supervision_s, 120.0);
        assert!(c.engine.mural_nodes.contains(&2));
        let Method::Improved(r) = c.engine.detection else {
            panic!("{:?}", c.engine.detection)
        };
        assert_eq!(r.confirm, 3);
        assert_eq!(r.heat_c, 58.0, "unset values keep their defaults");
        assert_eq!(c.tokens.role("o"), Some(Role::Operator));
        let paper: FileConfig =
            toml::from_str("[engine.detection]\nmethod = \"paper\"\nflame = 200.0\n").unwrap();
        assert!(matches!(paper.engine.detection, Method::Fixed(t) if t.flame == 200.0));
        let zoned: FileConfig = toml::from_str(
            "[[engine.zone]]\nname = \"hall\"\nnodes = [1, 2]\nmural = true\n\
             [[engine.zone]]\nname = \"store\"\nnodes = [3]\n",
        )
        .unwrap();
        assert_eq!(zoned.engine.zones.len(), 2);
        assert!(zoned.engine.zones[0].mural && !zoned.engine.zones[1].mural);
        for bad in [
            "[engine]\nsupervison_s = 1.0\n",
            "[engine.detection]\nmethod = \"improved\"\nconfrim = 2\n",
            "[tokens]\nadmin = \"x\"\n",
        ] {
            assert!(toml::from_str::<FileConfig>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn tokens_must_be_distinct_and_non_empty() {
        let t = |g: &str, o: &str| Tokens {
            gateway: Some(g.into()),
            operator: Some(o.into()),
            viewer: None,
        };
        assert!(matches!(
            t("a", "a").validated(0),
            Err(Error::Secret { .. })
        ));
        assert!(matches!(t("", "b").validated(0), Err(Error::Secret { .. })));
        assert!(matches!(
            Tokens::default().validated(0),
            Err(Error::Inconsistent(_))
        ));
        assert!(
            Tokens::default().validated(1).is_ok(),
            "identities instead of a token"
        );
        let ok = t("a", "b").validated(0).unwrap();
        assert_eq!(ok.role(""), None);
        assert_eq!(ok.role("a"), Some(Role::Gateway));
    }

    #[cfg(unix)]
    #[test]
    fn a_config_file_with_secrets_must_be_private() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("fire-wsn-cfgmode-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("fire.toml");
        let mode = |m| std::fs::set_permissions(&path, std::fs::Permissions::from_mode(m)).unwrap();
        std::fs::write(&path, "[tokens]\noperator = \"op-secret\"\n").unwrap();
        mode(0o644);
        let e = FileConfig::from_path(&path).unwrap_err().to_string();
        assert!(e.contains("holds secrets but its mode is 644"), "{e}");
        mode(0o600);
        assert!(FileConfig::from_path(&path).is_ok());
        // without secrets any mode will do
        std::fs::write(&path, "[[site]]\nname = \"annex\"\n").unwrap();
        mode(0o644);
        assert!(FileConfig::from_path(&path).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
