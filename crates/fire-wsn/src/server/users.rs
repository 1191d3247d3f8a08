//! People: users with Argon2id password hashes and a role per site (`[[user]]` tables), who
//! is behind a request ([`Who`]), and the dashboard's server-side sessions.
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

use argon2::password_hash::rand_core::{OsRng, RngCore};
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use argon2::{Algorithm, Argon2};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::proto::{Role, hex};
use crate::sync::lock;

/// A user's role at one site.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SiteRole {
    /// Reads.
    Viewer,
    /// Reads and commands.
    Operator,
    /// Reads and commands (and, as the server grows, administers).
    Admin,
}

impl SiteRole {
    /// The protocol role it acts with.
    pub fn role(self) -> Role {
        match self {
            SiteRole::Viewer => Role::Viewer,
            SiteRole::Operator | SiteRole::Admin => Role::Operator,
        }
    }
}

/// A user (`[[user]]` tables): a name, an Argon2id password hash (`fire-wsn hash-password`)
/// and a role per site.
#[derive(Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct User {
    /// The name (1-64 of `A-Z a-z 0-9 _ - .`); it goes into every audit entry.
    pub name: String,
    /// The PHC string of an Argon2id hash of the password.
    pub password_hash: String,
    /// Site → role; a site not listed is invisible to the user.
    pub roles: BTreeMap<String, SiteRole>,
}

impl std::fmt::Debug for User {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("User")
            .field("name", &self.name)
            .field("roles", &self.roles)
            .finish_non_exhaustive()
    }
}

/// The Argon2id PHC string of `password` with a fresh random salt (the `argon2` crate's
/// defaults: 19 MiB, 2 passes, 1 lane, as OWASP recommends).
pub fn hash_password(password: &str) -> Result<String, Error> {
    let salt = SaltString::generate(&mut OsRng);
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| Error::Secret {
            owner: "the password".into(),
            reason: format!("cannot hash it: {e}"),
        })
}

fn valid_user(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b))
}

/// Who is behind a connection or a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Who {
    /// A role token (the same role at every site).
    Token(Role),
    /// A user and their roles.
    User {
        name: String,
        roles: Arc<BTreeMap<String, SiteRole>>,
    },
}

impl Who {
    /// The role at `site`, if any.
    pub(crate) fn role_at(&self, site: &str) -> Option<Role> {
        match self {
            Who::Token(r) => Some(*r),
            Who::User { roles, .. } => roles.get(site).map(|r| r.role()),
        }
    }

    /// How audit entries name it, with the peer: `alice (http 10.0.0.7:5123)`.
    pub(crate) fn label(&self, peer: &str) -> String {
        match self {
            Who::Token(r) => format!("{r:?} token ({peer})").to_lowercase(),
            Who::User { name, .. } => format!("{name} ({peer})"),
        }
    }

    /// The user's name (tokens have none).
    #[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
    pub(crate) fn user(&self) -> Option<&str> {
        match self {
            Who::Token(_) => None,
            Who::User { name, .. } => Some(name),
        }
    }
}

/// The configured users, checked: names valid and unique, hashes Argon2id PHC strings, every
/// role's site configured. Only [`Users::new`] makes one.
pub(crate) struct Users {
    by_name: BTreeMap<String, (String, Arc<BTreeMap<String, SiteRole>>)>,
    /// Verified for unknown names, so that they take as long as known ones.
    decoy: String,
}

impl Users {
    pub(crate) fn new(users: &[User], sites: &BTreeSet<String>) -> Result<Self, Error> {
        let mut by_name = BTreeMap::new();
        for u in users {
            let name = &u.name;
            if !valid_user(name) {
                return Err(Error::InvalidName {
                    what: "user",
                    name: name.clone(),
                    rule: "1-64 of A-Z a-z 0-9 _ - .",
                });
            }
            let owner = || format!("user `{name}`");
            let h = PasswordHash::new(&u.password_hash).map_err(|e| Error::Secret {
                owner: owner(),
                reason: format!("password_hash is not a PHC string: {e}"),
            })?;
            if h.algorithm != Algorithm::Argon2id.ident() {
                return Err(Error::Secret {
                    owner: owner(),
                    reason: format!(
                        "password_hash uses `{}`; use Argon2id (fire-wsn hash-password)",
                        h.algorithm
                    ),
                });
            }
            if let Some(s) = u.roles.keys().find(|s| !sites.contains(*s)) {
                return Err(Error::Unknown {
                    what: "configured site",
                    name: s.clone(),
                    by: format!("user `{name}`'s roles"),
                });
            }
            let entry = (u.password_hash.clone(), Arc::new(u.roles.clone()));
            if by_name.insert(name.clone(), entry).is_some() {
                return Err(Error::Duplicate {
                    what: "user",
                    name: name.clone(),
                    detail: String::new(),
                });
            }
        }
        let mut pw = [0u8; 16];
        OsRng.fill_bytes(&mut pw);
        let decoy = hash_password(&hex(&pw))?;
        Ok(Self { by_name, decoy })
    }

    /// The user `name` if `password` is theirs (slow by design: run it off the async threads).
    pub(crate) fn authenticate(&self, name: &str, password: &str) -> Option<Who> {
        let (phc, roles) = match self.by_name.get(name) {
            Some((phc, roles)) => (phc.as_str(), Some(roles)),
            None => (self.decoy.as_str(), None),
        };
        let h = PasswordHash::new(phc).ok()?;
        let ok = Argon2::default()
            .verify_password(password.as_bytes(), &h)
            .is_ok();
        match (ok, roles) {
            (true, Some(roles)) => Some(Who::User {
                name: name.to_string(),
                roles: roles.clone(),
            }),
            _ => None,
        }
    }
}

/// How long a dashboard session lives at most.
pub const SESSION_TTL: Duration = Duration::from_secs(12 * 3600);
/// How long a dashboard session may go unused.
pub const SESSION_IDLE: Duration = Duration::from_secs(30 * 60);
/// Sessions kept at most; past it the one unused longest is dropped.
#[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
const SESSIONS: usize = 10_000;

#[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
struct Session {
    who: Who,
    created: Instant,
    used: Instant,
}

/// The dashboard's sessions: random ids (256 bits from the OS) mapped to who logged in; the
/// cookie holds only the id, so logging out (or expiry) revokes it for good.
#[derive(Default)]
#[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
pub(crate) struct Sessions {
    map: std::sync::Mutex<HashMap<String, Session>>,
}

#[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
impl Sessions {
    /// A new session for `who`; its id.
    pub(crate) fn create(&self, who: Who) -> String {
        let mut id = [0u8; 32];
        OsRng.fill_bytes(&mut id);
        let id = hex(&id);
        let now = Instant::now();
        let mut m = lock(&self.map);
        m.retain(|_, s| live(s, now));
        if m.len() >= SESSIONS
            && let Some(oldest) = m.iter().min_by_key(|(_, s)| s.used).map(|(k, _)| k.clone())
        {
            m.remove(&oldest);
        }
        m.insert(
            id.clone(),
            Session {
                who,
                created: now,
                used: now,
            },
        );
        id
    }

    /// Who holds session `id`, if it is live (and marks it used).
    pub(crate) fn get(&self, id: &str) -> Option<Who> {
        let now = Instant::now();
        let mut m = lock(&self.map);
        let s = m.get_mut(id)?;
        if !live(s, now) {
            m.remove(id);
            return None;
        }
        s.used = now;
        Some(s.who.clone())
    }

    /// Ends session `id`.
    pub(crate) fn revoke(&self, id: &str) {
        lock(&self.map).remove(id);
    }
}

#[cfg_attr(not(feature = "web"), allow(dead_code))] // the dashboard's; read by `web`
fn live(s: &Session, now: Instant) -> bool {
    now.duration_since(s.created) < SESSION_TTL && now.duration_since(s.used) < SESSION_IDLE
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sites() -> BTreeSet<String> {
        ["a", "b"].into_iter().map(String::from).collect()
    }

    #[test]
    fn a_user_is_who_their_password_says_with_their_roles_per_site() {
        let hash = hash_password("correct horse").unwrap();
        assert!(hash.starts_with("$argon2id$"), "{hash}");
        let users = Users::new(
            &[User {
                name: "alice".into(),
                password_hash: hash,
                roles: [("a".to_string(), SiteRole::Operator)].into(),
            }],
            &sites(),
        )
        .unwrap();
        let who = users.authenticate("alice", "correct horse").unwrap();
        assert_eq!(who.role_at("a"), Some(Role::Operator));
        assert_eq!(who.role_at("b"), None, "no role at b");
        assert_eq!(who.label("http x"), "alice (http x)");
        assert!(users.authenticate("alice", "wrong").is_none());
        assert!(users.authenticate("bob", "correct horse").is_none());
    }

    #[test]
    fn bad_users_are_refused_naming_the_value() {
        let ok = hash_password("pw").unwrap();
        let user = |name: &str, hash: &str, site: &str| User {
            name: name.into(),
            password_hash: hash.into(),
            roles: [(site.to_string(), SiteRole::Viewer)].into(),
        };
        let cases = [
            (vec![user("a b", &ok, "a")], "user name `a b`"),
            (vec![user("x", "plain", "a")], "not a PHC string"),
            (vec![user("x", &ok, "nowhere")], "site `nowhere`"),
            (
                vec![user("x", &ok, "a"), user("x", &ok, "b")],
                "configured twice",
            ),
        ];
        for (users, want) in cases {
            let e = Users::new(&users, &sites()).err().unwrap().to_string();
            assert!(e.contains(want), "{e}");
        }
        // another algorithm's PHC string
        let argon2i = Argon2::new(Algorithm::Argon2i, Default::default(), Default::default())
            .hash_password(b"pw", &SaltString::generate(&mut OsRng))
            .unwrap()
            .to_string();
        let e = Users::new(&[user("x", &argon2i, "a")], &sites())
            .err()
            .unwrap();
        assert!(e.to_string().contains("use Argon2id"), "{e}");
    }

    #[test]
    fn sessions_are_revoked_by_logout_and_ids_are_unguessable() {
        let s = Sessions::default();
        let id = s.create(Who::Token(Role::Viewer));
        assert_eq!(id.len(), 64);
        assert_eq!(s.get(&id), Some(Who::Token(Role::Viewer)));
        assert_ne!(s.create(Who::Token(Role::Viewer)), id);
        s.revoke(&id);
        assert_eq!(s.get(&id), None);
        // an idle session expires
        let old = s.create(Who::Token(Role::Operator));
        lock(&s.map).get_mut(&old).unwrap().used -= SESSION_IDLE;
        assert_eq!(s.get(&old), None);
    }
}
