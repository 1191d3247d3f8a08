//! TLS for the server's TCP listener and the peers that connect to it (rustls with the ring
//! provider): the server presents a certificate chain and key (PEM); gateways and clients
//! verify it against a CA certificate they are given and the address they dial (an IP address
//! needs an `IP:` subject name, a host name its DNS name), and send nothing, not even the
//! hello with their secret, before the handshake succeeded.
use std::path::Path;
use std::sync::Arc;

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpStream;

use crate::Error;

/// A byte stream to or from a peer: plain TCP or TLS over it.
pub trait Io: AsyncRead + AsyncWrite + Send + Unpin {}
impl<T: AsyncRead + AsyncWrite + Send + Unpin> Io for T {}

/// A boxed [`Io`].
pub type BoxIo = Box<dyn Io>;

/// The certificate chain and key a TLS listener presents (PEM files).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// The certificate chain, leaf first.
    pub cert: std::path::PathBuf,
    /// The private key (PKCS #8, PKCS #1 or SEC1).
    pub key: std::path::PathBuf,
}

/// ring rather than aws-lc-rs: a much lighter build (rustls deprecates ring's provider for
/// lacking post-quantum key exchange; X25519 is what peers here negotiate).
fn provider() -> Arc<rustls::crypto::CryptoProvider> {
    #[allow(deprecated)]
    Arc::new(rustls::crypto::ring::default_provider())
}

/// A file that is not the certificate or key it should be.
fn file_error(path: &Path, reason: impl std::fmt::Display) -> Error {
    Error::File {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// rustls refusing a configuration (`what`: the certificate or setting).
fn tls_error(what: String) -> impl FnOnce(rustls::Error) -> Error {
    move |e| Error::Device {
        what,
        reason: e.to_string(),
    }
}

/// A TLS acceptor for `files`.
pub fn acceptor(files: &TlsFiles) -> Result<tokio_rustls::TlsAcceptor, Error> {
    let bad = |p: &Path, e: rustls::pki_types::pem::Error| file_error(p, e);
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(&files.cert)
        .map_err(|e| bad(&files.cert, e))?
        .collect::<Result<_, _>>()
        .map_err(|e| bad(&files.cert, e))?;
    if chain.is_empty() {
        return Err(file_error(&files.cert, "no certificate in it"));
    }
    let key = PrivateKeyDer::from_pem_file(&files.key).map_err(|e| bad(&files.key, e))?;
    let cfg = rustls::ServerConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(tls_error("TLS".into()))?
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .map_err(tls_error(format!("TLS key {}", files.key.display())))?;
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(cfg)))
}

/// A TLS connector that trusts the certificates in `ca` (PEM) only.
pub fn connector(ca: &Path) -> Result<tokio_rustls::TlsConnector, Error> {
    let mut roots = rustls::RootCertStore::empty();
    let certs = CertificateDer::pem_file_iter(ca).map_err(|e| file_error(ca, e))?;
    for c in certs {
        let c = c.map_err(|e| file_error(ca, e))?;
        roots
            .add(c)
            .map_err(tls_error(format!("CA certificate {}", ca.display())))?;
    }
    if roots.is_empty() {
        return Err(file_error(ca, "no certificate in it"));
    }
    let cfg = rustls::ClientConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(tls_error("TLS".into()))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(tokio_rustls::TlsConnector::from(Arc::new(cfg)))
}

/// Connects to `addr` (`host:port`): over TLS verified by `tls` when given, else plain TCP.
pub async fn connect(addr: &str, tls: Option<&tokio_rustls::TlsConnector>) -> Result<BoxIo, Error> {
    let s = TcpStream::connect(addr)
        .await
        .map_err(Error::io(format!("connect to {addr}")))?;
    if let Err(e) = s.set_nodelay(true) {
        tracing::debug!(%addr, "nodelay: {e}");
    }
    let Some(tls) = tls else {
        return Ok(Box::new(s));
    };
    let host = addr
        .rsplit_once(':')
        .map_or(addr, |(h, _)| h)
        .trim_start_matches('[')
        .trim_end_matches(']');
    let name = ServerName::try_from(host.to_string()).map_err(|_| Error::Device {
        what: format!("`{host}`"),
        reason: "not a host name or address".into(),
    })?;
    let t = tls
        .connect(name, s)
        .await
        .map_err(|e| Error::Refused(format!("TLS to {addr}: {e}")))?;
    Ok(Box::new(t))
}
