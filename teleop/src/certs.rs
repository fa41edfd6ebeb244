//! Certificates: the console's own (self-signed, made on first use) and the link's (a lab CA
//! and one certificate per machine, `teleop link keys`). PEM text in, PEM text out; writing the
//! files (keys owner-only) is [`write_private`].

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use sha2::{Digest, Sha256};
use std::path::Path;

/// Why a certificate could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// rcgen refused (a name that is not a DNS name or an IP address, mostly).
    #[error("cannot make the certificate: {0}")]
    Make(#[from] rcgen::Error),
    /// A PEM file that holds no certificate or key.
    #[error("{what} {path}: {reason} (give a PEM file; delete it to have a new one made)")]
    Read {
        /// Certificate or key.
        what: &'static str,
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

/// The TLS primitives: *ring*'s (rustls deprecates it for lacking post-quantum key exchange;
/// aws-lc-rs, which has it, needs cmake and a C build on every CI run, and the console's and
/// the link's threat is a lab network today, not a recorded session decrypted years later).
#[allow(deprecated)]
pub fn provider() -> std::sync::Arc<rustls::crypto::CryptoProvider> {
    std::sync::Arc::new(rustls::crypto::ring::default_provider())
}

/// A certificate and its private key, PEM.
#[derive(Clone)]
pub struct Pem {
    /// The certificate.
    pub cert: String,
    /// Its private key (PKCS#8).
    pub key: String,
}

impl std::fmt::Debug for Pem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pem")
            .field("cert", &self.cert)
            .finish_non_exhaustive()
    }
}

fn params(common_name: &str, names: &[String]) -> Result<CertificateParams, CertError> {
    let mut p = CertificateParams::new(names.to_vec())?;
    p.distinguished_name.push(DnType::OrganizationName, "rgbd-teleop");
    p.distinguished_name.push(DnType::CommonName, common_name);
    Ok(p)
}

/// A self-signed server certificate for `names` (host names and IP addresses).
pub fn self_signed(common_name: &str, names: &[String]) -> Result<Pem, CertError> {
    let key = KeyPair::generate()?;
    let mut p = params(common_name, names)?;
    p.extended_key_usages.push(ExtendedKeyUsagePurpose::ServerAuth);
    let cert = p.self_signed(&key)?;
    Ok(Pem {
        cert: cert.pem(),
        key: key.serialize_pem(),
    })
}

/// A certificate authority that signs the machines' certificates.
pub struct Authority {
    issuer: Issuer<'static, KeyPair>,
    /// Its certificate and key.
    pub pem: Pem,
}

impl Authority {
    /// A new authority named `name`.
    pub fn new(name: &str) -> Result<Self, CertError> {
        let key = KeyPair::generate()?;
        let mut p = params(name, &[])?;
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature];
        let cert = p.self_signed(&key)?;
        let pem = Pem {
            cert: cert.pem(),
            key: key.serialize_pem(),
        };
        Ok(Self {
            issuer: Issuer::new(p, key),
            pem,
        })
    }

    /// A certificate for machine `machine` that serves and connects (both ends of a link are
    /// Zenoh peers), valid for `names`.
    pub fn issue(&self, machine: &str, names: &[String]) -> Result<Pem, CertError> {
        let key = KeyPair::generate()?;
        let mut p = params(machine, names)?;
        p.use_authority_key_identifier_extension = true;
        p.key_usages.push(KeyUsagePurpose::DigitalSignature);
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = p.signed_by(&key, &self.issuer)?;
        Ok(Pem {
            cert: cert.pem(),
            key: key.serialize_pem(),
        })
    }
}

/// The certificates in PEM text `pem` (DER).
pub fn certificates(
    pem: &str,
    path: &Path,
) -> Result<Vec<rustls::pki_types::CertificateDer<'static>>, CertError> {
    use rustls::pki_types::pem::PemObject;
    let read = |reason: String| CertError::Read {
        what: "certificate",
        path: path.display().to_string(),
        reason,
    };
    let certs = rustls::pki_types::CertificateDer::pem_slice_iter(pem.as_bytes())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| read(e.to_string()))?;
    if certs.is_empty() {
        return Err(read("no CERTIFICATE in it".into()));
    }
    Ok(certs)
}

/// The private key in PEM text `pem`.
pub fn private_key(pem: &str, path: &Path) -> Result<rustls::pki_types::PrivateKeyDer<'static>, CertError> {
    use rustls::pki_types::pem::PemObject;
    rustls::pki_types::PrivateKeyDer::from_pem_slice(pem.as_bytes()).map_err(|e| CertError::Read {
        what: "key",
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// The SHA-256 fingerprint of a certificate (DER), as browsers show it: colon-separated hex.
pub fn fingerprint(der: &[u8]) -> String {
    Sha256::digest(der)
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(":")
}

/// Writes `contents` to `path`, readable and writable by its owner only (created so: there is
/// no moment at which another user could open it).
pub fn write_private(path: &Path, contents: &str) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)?;
    f.write_all(contents.as_bytes())?;
    f.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_machine_certificate_chains_to_its_authority_and_not_to_another() {
        let ca = Authority::new("lab").unwrap();
        let other = Authority::new("lab").unwrap();
        let robot = ca
            .issue("robot", &["robot.lab".into(), "192.168.1.20".into()])
            .unwrap();
        let p = Path::new("robot.pem");
        let leaf = certificates(&robot.cert, p).unwrap().remove(0);
        private_key(&robot.key, p).unwrap();
        let verify = |ca_pem: &str| {
            let mut roots = rustls::RootCertStore::empty();
            roots.add(certificates(ca_pem, p).unwrap().remove(0)).unwrap();
            let v = rustls::server::WebPkiClientVerifier::builder_with_provider(roots.into(), provider())
                .build()
                .unwrap();
            v.verify_client_cert(&leaf, &[], rustls::pki_types::UnixTime::now())
                .is_ok()
        };
        assert!(verify(&ca.pem.cert), "signed by its authority");
        assert!(
            !verify(&other.pem.cert),
            "another lab's authority does not vouch for it"
        );
    }

    #[test]
    fn fingerprints_are_sha256_colon_hex_and_bad_pem_is_an_error() {
        let c = self_signed("console", &["localhost".into()]).unwrap();
        let der = certificates(&c.cert, Path::new("c.pem")).unwrap().remove(0);
        let f = fingerprint(&der);
        assert_eq!(f.len(), 32 * 3 - 1);
        assert_eq!(f, fingerprint(&der));
        let e = certificates("not a certificate", Path::new("x.pem")).unwrap_err();
        assert!(e.to_string().contains("x.pem"), "{e}");
        assert!(
            private_key(&c.cert, Path::new("c.pem")).is_err(),
            "a certificate is no key"
        );
    }

    #[test]
    fn private_files_are_owner_only() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("teleop_certs_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("k.pem");
        write_private(&p, "secret").unwrap();
        write_private(&p, "secret again").unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o600);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "secret again");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
