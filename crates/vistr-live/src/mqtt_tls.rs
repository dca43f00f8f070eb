//! How an MQTT link proves itself to its broker and checks it (feature `mqtt`): the user
//! name and password of [`MqttSecurity`], and for an `mqtts://` broker a TLS client
//! configuration (rustls, with the `ring` provider).

use std::path::Path;
use std::sync::Arc;

use rumqttc::{MqttOptions, TlsConfiguration, Transport};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use rustls::{ClientConfig, RootCertStore};

use crate::config::{BrokerSpec, MqttSecurity};

/// What `security` makes of a connection to `broker`, built once for every connection of
/// a link.
pub struct Credentials {
    login: Option<(String, String)>,
    tls: Option<Arc<ClientConfig>>,
}

impl Credentials {
    /// Reads the password file and the PEM files `security` names.
    ///
    /// # Errors
    /// A file that cannot be read or holds no usable certificate or key, or no trusted
    /// root on a system whose roots are asked for.
    pub fn new(broker: &BrokerSpec, security: &MqttSecurity) -> Result<Self, String> {
        let login = match &security.username {
            Some(user) => Some((user.clone(), security.password()?.unwrap_or_default())),
            None => None,
        };
        let tls = if broker.tls { Some(Arc::new(client_config(security)?)) } else { None };
        Ok(Self { login, tls })
    }

    /// Sets the user name and password, and TLS, on `options`.
    pub fn apply(&self, options: &mut MqttOptions) {
        if let Some((user, password)) = &self.login {
            options.set_credentials(user, password);
        }
        if let Some(config) = &self.tls {
            options.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(Arc::clone(config))));
        }
    }
}

/// The TLS client configuration: the broker's certificate must chain to `ca_file`'s
/// certificates (or the system's roots), and the watch shows its own certificate when
/// given one.
fn client_config(security: &MqttSecurity) -> Result<ClientConfig, String> {
    let mut roots = RootCertStore::empty();
    match &security.ca_file {
        Some(path) => {
            for cert in certificates(path)? {
                roots.add(cert).map_err(|e| format!("{}: not a usable CA certificate: {e}", path.display()))?;
            }
        }
        None => {
            // Unparseable system roots are skipped, as browsers do; none at all is an error.
            let native = rustls_native_certs::load_native_certs();
            roots.add_parsable_certificates(native.certs);
            if roots.is_empty() {
                return Err(
                    "no trusted root certificate on this system: give the broker's CA (ca_file, --mqtt-ca)".into()
                );
            }
        }
    }
    // rustls 0.23.48 deprecates ring's provider for lacking post-quantum key exchange; its
    // replacement, aws-lc-rs, builds a large C library (CMake on some systems). Brokers
    // negotiate X25519 or P-256 with ring, as with OpenSSL clients.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let builder = ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("TLS: {e}"))?
        .with_root_certificates(roots);
    match (&security.client_cert, &security.client_key) {
        (Some(cert), Some(key_path)) => {
            let chain = certificates(cert)?;
            let key = PrivateKeyDer::from_pem_file(key_path)
                .map_err(|e| format!("{}: not a PEM private key: {e}", key_path.display()))?;
            builder.with_client_auth_cert(chain, key).map_err(|e| format!("{}: {e}", cert.display()))
        }
        _ => Ok(builder.with_no_client_auth()),
    }
}

/// The PEM certificates in `path`: at least one.
fn certificates(path: &Path) -> Result<Vec<CertificateDer<'static>>, String> {
    let unreadable = |e: rustls::pki_types::pem::Error| format!("{}: cannot be read as PEM: {e}", path.display());
    let certs =
        CertificateDer::pem_file_iter(path).map_err(unreadable)?.collect::<Result<Vec<_>, _>>().map_err(unreadable)?;
    if certs.is_empty() {
        return Err(format!("{}: no PEM certificate in it", path.display()));
    }
    Ok(certs)
}
