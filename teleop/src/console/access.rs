//! Who may use the console, decided from a request's headers alone (no I/O, so the tests drive
//! every case directly).
//!
//! The console drives a robot and shows the operator's camera, so every request must
//! 1. name one of the console's own hosts in `Host` (a DNS-rebinding page names its own:
//!    421);
//! 2. come from the console's own page or from a script, never from another page: a foreign
//!    `Origin` (403), or a browser's `Sec-Fetch-Site` saying another site or another origin of
//!    the same site (another port on 127.0.0.1 is the same *site*, so a `SameSite=Strict` cookie
//!    alone would not stop it; 403);
//! 3. carry a valid token: the session cookie the token URL sets, or `Authorization: Bearer`
//!    (401 otherwise); the operator's token may act, the viewer's only look (403);
//! 4. change state only by `POST` with a JSON body (`Content-Type: application/json`: no HTML
//!    form can send one, and a page of another origin cannot without a preflight, which the
//!    console never grants; 415).

use std::fmt::Write as _;

/// A secret that grants a role: 256 random bits, as 64 hex digits.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(String);

impl Token {
    /// A fresh token from the operating system's random source.
    pub fn generate() -> std::io::Result<Self> {
        let mut bytes = [0u8; 32];
        let mut filled = 0;
        while filled < bytes.len() {
            filled += rustix::rand::getrandom(&mut bytes[filled..], rustix::rand::GetRandomFlags::empty())?;
        }
        let mut hex = String::with_capacity(64);
        for b in bytes {
            let _ = write!(hex, "{b:02x}");
        }
        Ok(Self(hex))
    }

    /// The token as text (for the URL and the cookie).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether `given` is this token, in time that does not depend on where they differ.
    pub fn matches(&self, given: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), given.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(..)")
    }
}

/// What a token lets its holder do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Everything: look, press the buttons, run the wizard.
    Operator,
    /// Look only: the page, the state, the views, the WebSocket.
    Viewer,
}

/// Why a request was refused; each maps to one HTTP status.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No `Host`, or one the console does not answer to.
    #[error("this console does not answer to host `{0}`")]
    Host(String),
    /// Sent by a page of another origin.
    #[error("requests from {0} are not accepted: only the console's own page may use it")]
    Origin(String),
    /// No token, or a wrong one.
    #[error("no valid token: open the URL teleop printed (or run `teleop console-url`), or send `Authorization: Bearer TOKEN`")]
    Token,
    /// The viewer's token, for an action.
    #[error("the viewer's token can look but not act")]
    ViewerCannotAct,
    /// A state change that is not `POST` with a JSON body.
    #[error("actions are POST with a JSON body (Content-Type: application/json)")]
    NotJson,
}

impl Refusal {
    /// The HTTP status it is answered with.
    pub fn status(&self) -> u16 {
        match self {
            Self::Host(_) => 421,
            Self::Origin(_) | Self::ViewerCannotAct => 403,
            Self::Token => 401,
            Self::NotJson => 415,
        }
    }
}

/// The facts of one request that access depends on (header values as sent, if sent).
#[derive(Debug, Default, Clone, Copy)]
pub struct Request<'a> {
    /// Whether the request changes state (every POST; the buttons).
    pub acts: bool,
    /// `Host`.
    pub host: Option<&'a str>,
    /// `Origin`.
    pub origin: Option<&'a str>,
    /// `Sec-Fetch-Site` (browsers send it on every request).
    pub fetch_site: Option<&'a str>,
    /// `Authorization`.
    pub authorization: Option<&'a str>,
    /// `Cookie`.
    pub cookie: Option<&'a str>,
    /// `Content-Type`.
    pub content_type: Option<&'a str>,
}

/// The console's hosts, scheme and tokens.
#[derive(Debug, Clone)]
pub struct Access {
    hosts: Vec<String>,
    https: bool,
    operator: Token,
    viewer: Token,
    cookie: String,
}

impl Access {
    /// Access for a console on `port` answering to `names` (host names or IP addresses, without
    /// the port; IPv6 addresses bare or bracketed), over HTTPS when `https`.
    pub fn new(names: &[String], port: u16, https: bool, operator: Token, viewer: Token) -> Self {
        let mut hosts: Vec<String> = names
            .iter()
            .map(|n| {
                let n = n.trim().trim_start_matches('[').trim_end_matches(']');
                if n.contains(':') {
                    format!("[{n}]:{port}").to_ascii_lowercase()
                } else {
                    format!("{n}:{port}").to_ascii_lowercase()
                }
            })
            .collect();
        hosts.sort();
        hosts.dedup();
        Self {
            hosts,
            https,
            operator,
            viewer,
            // cookies are shared by every port of a host: one name per console port
            cookie: format!("rgbd_teleop_{port}"),
        }
    }

    /// The `HOST:PORT` values the console answers to.
    pub fn hosts(&self) -> &[String] {
        &self.hosts
    }

    /// The operator's token.
    pub fn operator_token(&self) -> &Token {
        &self.operator
    }

    /// The viewer's token.
    pub fn viewer_token(&self) -> &Token {
        &self.viewer
    }

    /// The name of the session cookie.
    pub fn cookie_name(&self) -> &str {
        &self.cookie
    }

    /// The `Set-Cookie` value that opens a session for `token`.
    pub fn set_cookie(&self, token: &Token) -> String {
        let secure = if self.https { "; Secure" } else { "" };
        format!(
            "{}={}; Path=/; HttpOnly; SameSite=Strict{secure}",
            self.cookie,
            token.as_str()
        )
    }

    /// The role a token given in a URL grants, if it is one of the two.
    pub fn role_of(&self, token: &str) -> Option<Role> {
        if self.operator.matches(token) {
            Some(Role::Operator)
        } else if self.viewer.matches(token) {
            Some(Role::Viewer)
        } else {
            None
        }
    }

    /// Checks the host and the sender, not the token (the token URL's own check).
    pub fn check_sender(&self, r: &Request<'_>) -> Result<(), Refusal> {
        let host = r.host.unwrap_or("").trim().to_ascii_lowercase();
        if !self.hosts.contains(&host) {
            return Err(Refusal::Host(r.host.unwrap_or("(none)").to_owned()));
        }
        if let Some(origin) = r.origin {
            let scheme = if self.https { "https" } else { "http" };
            if origin.to_ascii_lowercase() != format!("{scheme}://{host}") {
                return Err(Refusal::Origin(origin.to_owned()));
            }
        }
        // `none`: the operator opened the URL; absent: not a browser (a script)
        match r.fetch_site {
            None | Some("same-origin") | Some("none") => Ok(()),
            Some(other) => Err(Refusal::Origin(format!("a {other} page"))),
        }
    }

    /// Whether the request may go on, and as whom.
    pub fn check(&self, r: &Request<'_>) -> Result<Role, Refusal> {
        self.check_sender(r)?;
        let bearer = r
            .authorization
            .and_then(|a| a.trim().strip_prefix("Bearer "))
            .map(str::trim);
        let cookie = r.cookie.and_then(|c| {
            c.split(';')
                .filter_map(|kv| kv.trim().split_once('='))
                .find(|(k, _)| *k == self.cookie)
                .map(|(_, v)| v.trim())
        });
        let role = bearer
            .or(cookie)
            .and_then(|t| self.role_of(t))
            .ok_or(Refusal::Token)?;
        if r.acts {
            if role == Role::Viewer {
                return Err(Refusal::ViewerCannotAct);
            }
            let json = r
                .content_type
                .and_then(|c| c.split(';').next())
                .is_some_and(|c| c.trim().eq_ignore_ascii_case("application/json"));
            if !json {
                return Err(Refusal::NotJson);
            }
        }
        Ok(role)
    }
}

/// The names a console bound to `addr` answers to: the loopback names for a loopback address,
/// the address itself, `extra` (the configuration's), and for an unspecified address (0.0.0.0,
/// ::) the machine's host name and every address of its interfaces.
pub fn host_names(
    addr: std::net::SocketAddr,
    extra: &[String],
    interfaces: &[std::net::IpAddr],
) -> Vec<String> {
    let ip = addr.ip();
    let mut names = vec!["localhost".to_owned(), "127.0.0.1".to_owned(), "::1".to_owned()];
    if !ip.is_loopback() && !ip.is_unspecified() {
        names.push(ip.to_string());
    }
    if ip.is_unspecified() {
        names.extend(interfaces.iter().map(|i| i.to_string()));
        let node = rustix::system::uname();
        let host = node.nodename().to_string_lossy().into_owned();
        if !host.is_empty() {
            names.push(host);
        }
    }
    names.extend(extra.iter().cloned());
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    fn access(https: bool) -> Access {
        let names = host_names("127.0.0.1:7070".parse().unwrap(), &["teleop.lab".into()], &[]);
        Access::new(&names, 7070, https, Token("a".repeat(64)), Token("b".repeat(64)))
    }

    fn page<'a>(cookie: &'a str) -> Request<'a> {
        Request {
            host: Some("127.0.0.1:7070"),
            origin: Some("http://127.0.0.1:7070"),
            fetch_site: Some("same-origin"),
            cookie: Some(cookie),
            ..Default::default()
        }
    }

    #[test]
    fn tokens_are_random_256_bit_hex_and_compare_whole() {
        let (a, b) = (Token::generate().unwrap(), Token::generate().unwrap());
        assert_ne!(a, b);
        assert_eq!(a.as_str().len(), 64);
        assert!(a.as_str().bytes().all(|c| c.is_ascii_hexdigit()));
        assert!(a.matches(a.as_str()));
        assert!(!a.matches(&a.as_str()[..63]));
        assert!(!a.matches(""));
        assert_eq!(format!("{a:?}"), "Token(..)", "never logged");
    }

    #[test]
    fn the_operators_page_with_its_cookie_may_look_and_act() {
        let a = access(false);
        let cookie = format!("other=1; rgbd_teleop_7070={}", "a".repeat(64));
        assert_eq!(a.check(&page(&cookie)), Ok(Role::Operator));
        let post = Request {
            acts: true,
            content_type: Some("application/json; charset=utf-8"),
            ..page(&cookie)
        };
        assert_eq!(a.check(&post), Ok(Role::Operator));
    }

    #[test]
    fn a_script_with_the_bearer_token_needs_no_origin() {
        let a = access(false);
        let bearer = format!("Bearer {}", "a".repeat(64));
        let r = Request {
            host: Some("localhost:7070"),
            authorization: Some(&bearer),
            acts: true,
            content_type: Some("application/json"),
            ..Default::default()
        };
        assert_eq!(a.check(&r), Ok(Role::Operator));
        let named = Request {
            host: Some("TELEOP.lab:7070"),
            ..r
        };
        assert_eq!(a.check(&named), Ok(Role::Operator), "a configured name");
    }

    #[test]
    fn no_token_or_a_wrong_one_is_401() {
        let a = access(false);
        let none = Request {
            cookie: None,
            ..page("")
        };
        assert_eq!(a.check(&none).unwrap_err().status(), 401);
        let wrong = format!("rgbd_teleop_7070={}", "c".repeat(64));
        assert_eq!(a.check(&page(&wrong)), Err(Refusal::Token));
        // another console's cookie (another port) is not this one's
        let other = format!("rgbd_teleop_7071={}", "a".repeat(64));
        assert_eq!(a.check(&page(&other)), Err(Refusal::Token));
    }

    #[test]
    fn a_foreign_host_is_421_whatever_the_token() {
        let a = access(false);
        let cookie = format!("rgbd_teleop_7070={}", "a".repeat(64));
        for host in [Some("evil.example:7070"), Some("127.0.0.1:7071"), None] {
            let r = Request {
                host,
                origin: None,
                ..page(&cookie)
            };
            assert_eq!(a.check(&r).unwrap_err().status(), 421, "{host:?}");
        }
    }

    #[test]
    fn another_origin_is_403_even_with_the_operators_cookie() {
        let a = access(false);
        let cookie = format!("rgbd_teleop_7070={}", "a".repeat(64));
        for origin in [
            "http://127.0.0.1:8000",
            "http://evil.example",
            "https://127.0.0.1:7070",
            "null",
        ] {
            let r = Request {
                origin: Some(origin),
                ..page(&cookie)
            };
            assert_eq!(a.check(&r), Err(Refusal::Origin(origin.into())), "{origin}");
        }
        // an <img> or a navigation from another port sends no Origin, but says where it is from
        for site in ["same-site", "cross-site"] {
            let r = Request {
                origin: None,
                fetch_site: Some(site),
                ..page(&cookie)
            };
            assert_eq!(a.check(&r).unwrap_err().status(), 403, "{site}");
        }
        let typed = Request {
            origin: None,
            fetch_site: Some("none"),
            ..page(&cookie)
        };
        assert_eq!(a.check(&typed), Ok(Role::Operator), "the operator typed the URL");
    }

    #[test]
    fn the_viewer_looks_and_cannot_act() {
        let a = access(false);
        let cookie = format!("rgbd_teleop_7070={}", "b".repeat(64));
        assert_eq!(a.check(&page(&cookie)), Ok(Role::Viewer));
        let post = Request {
            acts: true,
            content_type: Some("application/json"),
            ..page(&cookie)
        };
        assert_eq!(a.check(&post).unwrap_err().status(), 403);
    }

    #[test]
    fn actions_need_a_json_body() {
        let a = access(false);
        let cookie = format!("rgbd_teleop_7070={}", "a".repeat(64));
        for ct in [
            None,
            Some("text/plain"),
            Some("application/x-www-form-urlencoded"),
            Some("multipart/form-data"),
        ] {
            let r = Request {
                acts: true,
                content_type: ct,
                ..page(&cookie)
            };
            assert_eq!(a.check(&r).unwrap_err().status(), 415, "{ct:?}");
        }
    }

    #[test]
    fn over_https_the_origin_and_the_cookie_say_https() {
        let a = access(true);
        let cookie = format!("rgbd_teleop_7070={}", "a".repeat(64));
        assert_eq!(
            a.check(&page(&cookie)),
            Err(Refusal::Origin("http://127.0.0.1:7070".into()))
        );
        let r = Request {
            origin: Some("https://127.0.0.1:7070"),
            ..page(&cookie)
        };
        assert_eq!(a.check(&r), Ok(Role::Operator));
        assert!(a.set_cookie(a.operator_token()).ends_with("; Secure"));
        assert!(access(false)
            .set_cookie(a.operator_token())
            .contains("HttpOnly; SameSite=Strict"));
    }

    #[test]
    fn an_unspecified_address_answers_to_its_interfaces_and_host_name() {
        let ifs = ["192.168.1.20".parse().unwrap(), "fe80::1".parse().unwrap()];
        let names = host_names("0.0.0.0:7070".parse().unwrap(), &[], &ifs);
        let a = Access::new(&names, 7070, true, Token("a".repeat(64)), Token("b".repeat(64)));
        for h in [
            "192.168.1.20:7070",
            "[fe80::1]:7070",
            "localhost:7070",
            "[::1]:7070",
        ] {
            assert!(a.hosts().contains(&h.to_owned()), "{h}: {:?}", a.hosts());
        }
        assert!(
            !a.hosts().contains(&"0.0.0.0:7070".to_owned()),
            "no one browses to 0.0.0.0"
        );
    }
}
