//! HTTPS for a console served beyond loopback: the certificate the configuration names, or a
//! self-signed one made on first use (kept under the cache, its key owner-only), and an axum
//! listener that does each TLS handshake in a task of its own (a client that stalls its
//! handshake holds up no one else).

use crate::certs::{self, CertError};
use crate::config::ConsoleConfig;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio_rustls::server::TlsStream;
use tokio_rustls::TlsAcceptor;

/// Why HTTPS could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A certificate or key file that cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a certificate, or not its key.
    #[error(transparent)]
    Cert(#[from] CertError),
    /// rustls refused the pair.
    #[error("the console's certificate and key do not go together: {0}")]
    Rustls(#[from] rustls::Error),
    /// Only one of the two given.
    #[error("[console] gives tls_cert without tls_key or the other way round: give both, or neither for a self-signed one")]
    Half,
}

/// A console's certificate, ready to serve.
pub struct ServerTls {
    /// What serves it.
    pub acceptor: TlsAcceptor,
    /// The certificate's SHA-256 fingerprint, for the operator to check in the browser.
    pub fingerprint: String,
    /// Where the certificate is.
    pub cert_path: PathBuf,
}

fn read(path: &Path) -> Result<String, TlsError> {
    std::fs::read_to_string(path).map_err(|source| TlsError::Io {
        path: path.to_owned(),
        source,
    })
}

/// The configuration's certificate, or the self-signed one under `dir` (made now for `names`
/// when there is none).
pub fn load(config: &ConsoleConfig, dir: &Path, names: &[String]) -> Result<ServerTls, TlsError> {
    let (cert_path, key_path) = match (&config.tls_cert, &config.tls_key) {
        (Some(c), Some(k)) => (c.clone(), k.clone()),
        (None, None) => {
            let (c, k) = (dir.join("console.pem"), dir.join("console.key"));
            if !c.exists() || !k.exists() {
                let io = |source| TlsError::Io {
                    path: dir.to_owned(),
                    source,
                };
                std::fs::create_dir_all(dir).map_err(io)?;
                let pem = certs::self_signed("rgbd-teleop console", names)?;
                certs::write_private(&k, &pem.key).map_err(io)?;
                std::fs::write(&c, &pem.cert).map_err(io)?;
                tracing::info!(cert = %c.display(), "made a self-signed certificate for the console");
            }
            (c, k)
        }
        _ => return Err(TlsError::Half),
    };
    let chain = certs::certificates(&read(&cert_path)?, &cert_path)?;
    let key = certs::private_key(&read(&key_path)?, &key_path)?;
    let fingerprint = certs::fingerprint(&chain[0]);
    let server = rustls::ServerConfig::builder_with_provider(certs::provider())
        .with_safe_default_protocol_versions()?
        .with_no_client_auth()
        .with_single_cert(chain, key)?;
    Ok(ServerTls {
        acceptor: TlsAcceptor::from(Arc::new(server)),
        fingerprint,
        cert_path,
    })
}

/// A TCP listener whose connections are TLS (for `axum::serve`).
pub struct TlsListener {
    ready: tokio::sync::mpsc::Receiver<(TlsStream<TcpStream>, std::net::SocketAddr)>,
    addr: std::net::SocketAddr,
}

impl TlsListener {
    /// Accepts on `tcp`, handshakes with `acceptor` (10 s at most each). Call within the runtime.
    pub fn new(tcp: TcpListener, acceptor: TlsAcceptor) -> std::io::Result<Self> {
        let addr = tcp.local_addr()?;
        let (tx, ready) = tokio::sync::mpsc::channel(16);
        tokio::spawn(async move {
            loop {
                let (stream, peer) = match tcp.accept().await {
                    Ok(c) => c,
                    Err(e) => {
                        tracing::debug!(error = %e, "console: accept failed");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                };
                let (acceptor, handed) = (acceptor.clone(), tx.clone());
                tokio::spawn(async move {
                    match tokio::time::timeout(Duration::from_secs(10), acceptor.accept(stream)).await {
                        Ok(Ok(tls)) => {
                            let _ = handed.send((tls, peer)).await;
                        }
                        Ok(Err(e)) => tracing::debug!(%peer, error = %e, "console: TLS handshake refused"),
                        Err(_) => tracing::debug!(%peer, "console: TLS handshake timed out"),
                    }
                });
                if tx.is_closed() {
                    return;
                }
            }
        });
        Ok(Self { ready, addr })
    }
}

impl axum::serve::Listener for TlsListener {
    type Io = TlsStream<TcpStream>;
    type Addr = std::net::SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        match self.ready.recv().await {
            Some(c) => c,
            // the accepting task ended (the runtime is stopping): never accept again
            None => std::future::pending().await,
        }
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        Ok(self.addr)
    }
}
