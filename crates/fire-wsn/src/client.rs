//! A client connection to the server: watch readings and events, query status, command.
use tokio::io::{AsyncWriteExt, ReadHalf, WriteHalf};
use tokio_stream::StreamExt;
use tokio_util::codec::{FramedRead, LinesCodec};

use crate::Error;
use crate::proto::{self, Command, Down, Hello, MAX_LINE, Role, Up};
use crate::tls::BoxIo;

/// An open, welcomed client connection.
pub struct Client {
    lines: FramedRead<ReadHalf<BoxIo>, LinesCodec>,
    wr: WriteHalf<BoxIo>,
    role: Role,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("role", &self.role).finish()
    }
}

impl Client {
    /// Connects over plain TCP and says hello with `token`; refused tokens are an error.
    pub async fn connect(addr: &str, token: &str) -> Result<Client, Error> {
        Self::connect_with(addr, token, None).await
    }

    /// Connects (over TLS verified by `tls` when given, see [`crate::tls::connector`]) and
    /// says hello with `token`; refused tokens, and a server whose certificate does not
    /// verify, are an error (the token is sent only after the handshake).
    pub async fn connect_with(
        addr: &str,
        token: &str,
        tls: Option<&tokio_rustls::TlsConnector>,
    ) -> Result<Client, Error> {
        Self::open(addr, None, token, tls).await
    }

    /// Connects as `user` with `password` (over TLS verified by `tls` when given); the role
    /// is the user's at the server's own site.
    pub async fn login(
        addr: &str,
        user: &str,
        password: &str,
        tls: Option<&tokio_rustls::TlsConnector>,
    ) -> Result<Client, Error> {
        Self::open(addr, Some(user), password, tls).await
    }

    /// [`Client::login`] as `user` with the password `secret`, or, without a user,
    /// [`Client::connect_with`] the role token `secret`.
    pub async fn connect_as(
        addr: &str,
        user: Option<&str>,
        secret: &str,
        tls: Option<&tokio_rustls::TlsConnector>,
    ) -> Result<Client, Error> {
        Self::open(addr, user, secret, tls).await
    }

    async fn open(
        addr: &str,
        user: Option<&str>,
        token: &str,
        tls: Option<&tokio_rustls::TlsConnector>,
    ) -> Result<Client, Error> {
        let s = crate::tls::connect(addr, tls).await?;
        let (rd, wr) = tokio::io::split(s);
        let mut c = Client {
            lines: FramedRead::new(rd, LinesCodec::new_with_max_length(MAX_LINE)),
            wr,
            role: Role::Viewer,
        };
        c.send(&Up::Hello {
            hello: Hello::Client,
            token: token.to_string(),
            gateway: None,
            user: user.map(str::to_string),
        })
        .await?;
        match c.recv().await? {
            Some(Down::Welcome { role }) => {
                c.role = role;
                Ok(c)
            }
            Some(Down::Error { error }) => Err(Error::Refused(error)),
            other => Err(Error::Protocol(format!(
                "expected a welcome, got {other:?}"
            ))),
        }
    }

    /// The role the token gave.
    pub fn role(&self) -> Role {
        self.role
    }

    /// Sends one line.
    pub async fn send(&mut self, up: &Up) -> Result<(), Error> {
        self.wr
            .write_all(proto::line(up).as_bytes())
            .await
            .map_err(Error::io("send to the server"))
    }

    /// The next line (`None`: the server closed the connection).
    pub async fn recv(&mut self) -> Result<Option<Down>, Error> {
        match self.lines.next().await {
            None => Ok(None),
            Some(Err(e)) => Err(Error::Protocol(e.to_string())),
            Some(Ok(l)) => serde_json::from_str(&l)
                .map(Some)
                .map_err(|e| Error::Protocol(format!("{e}: {l}"))),
        }
    }

    /// Sends a command and waits for its result: `Ok(detail)` if executed,
    /// [`Error::Refused`] if refused or failed.
    pub async fn command(&mut self, command: Command) -> Result<String, Error> {
        self.send(&Up::Command { command }).await?;
        loop {
            match self.recv().await? {
                Some(Down::Result {
                    ok: true, detail, ..
                }) => return Ok(detail),
                Some(Down::Result { detail, .. }) => return Err(Error::Refused(detail)),
                Some(Down::Error { error }) => return Err(Error::Refused(error)),
                Some(_) => {}
                None => return Err(Error::Protocol("the server closed the connection".into())),
            }
        }
    }
}
