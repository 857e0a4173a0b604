//! [`Certificates`]: a deployment's own certificate authority, the router's TLS certificate and
//! one client certificate per identity (issue #15, item 15), for zenoh's TLS transport with
//! mutual authentication. The router's ACL then matches identities by the client
//! certificate's common name (`AccessControl::to_json(Identify::Certificate)`).
//!
//! rcgen (already the XR bridge's) signs everything; ECDSA P-256 keys. Pure: PEM text out, the
//! CLI writes the files (`spirit certs`).

use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose,
};

/// One certificate and its private key, PEM.
#[derive(Debug, Clone)]
pub struct IssuedCert {
    /// The file stem: `ca`, `router`, or the identity's user name (the certificate's CN).
    pub name: String,
    /// The certificate (PEM).
    pub cert_pem: String,
    /// Its private key (PEM, PKCS#8). Keep it secret.
    pub key_pem: String,
}

/// A deployment's certificates.
#[derive(Debug, Clone)]
pub struct Certificates {
    /// The certificate authority every party trusts (`root_ca_certificate`).
    pub ca: IssuedCert,
    /// The router's server certificate, valid for the hosts it was issued for.
    pub router: IssuedCert,
    /// One client certificate per identity, common name = the identity.
    pub clients: Vec<IssuedCert>,
}

impl Certificates {
    /// Issues a new authority, a router certificate for `router_hosts` (DNS names or IP
    /// addresses clients connect to, e.g. `localhost`, `127.0.0.1`, `router.lab`) and a client
    /// certificate for each of `identities`.
    pub fn issue(router_hosts: &[String], identities: &[String]) -> Result<Self, String> {
        if router_hosts.is_empty() {
            return Err("the router certificate needs at least one host (--host)".into());
        }
        let ca_key = KeyPair::generate().map_err(err("CA key"))?;
        let mut ca_params = CertificateParams::new(Vec::new()).map_err(err("CA"))?;
        ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        ca_params.distinguished_name = name("spirit deployment CA");
        ca_params.key_usages = vec![
            KeyUsagePurpose::KeyCertSign,
            KeyUsagePurpose::CrlSign,
            KeyUsagePurpose::DigitalSignature,
        ];
        let ca_cert = ca_params.self_signed(&ca_key).map_err(err("CA"))?;
        let ca = IssuedCert {
            name: "ca".into(),
            cert_pem: ca_cert.pem(),
            key_pem: ca_key.serialize_pem(),
        };
        let issuer = Issuer::new(ca_params, ca_key);
        let leaf = |stem: &str,
                    common_name: &str,
                    sans: Vec<String>,
                    usage: ExtendedKeyUsagePurpose|
         -> Result<IssuedCert, String> {
            let key = KeyPair::generate().map_err(err(stem))?;
            let mut params = CertificateParams::new(sans).map_err(err(stem))?;
            params.distinguished_name = name(common_name);
            params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
            params.extended_key_usages = vec![usage];
            let cert = params.signed_by(&key, &issuer).map_err(err(stem))?;
            Ok(IssuedCert {
                name: stem.to_string(),
                cert_pem: cert.pem(),
                key_pem: key.serialize_pem(),
            })
        };
        let router = leaf(
            "router",
            "spirit router",
            router_hosts.to_vec(),
            ExtendedKeyUsagePurpose::ServerAuth,
        )?;
        let clients = identities
            .iter()
            .map(|id| leaf(id, id, Vec::new(), ExtendedKeyUsagePurpose::ClientAuth))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            ca,
            router,
            clients,
        })
    }
}

/// An rcgen error, named by what was being made.
fn err(what: &str) -> impl Fn(rcgen::Error) -> String + '_ {
    move |e| format!("{what}: {e}")
}

fn name(common_name: &str) -> DistinguishedName {
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, common_name);
    dn
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_deployment_gets_a_ca_a_router_and_one_client_per_identity() {
        let certs = Certificates::issue(
            &["localhost".into(), "127.0.0.1".into()],
            &["robot-r1".into(), "supervisor".into()],
        )
        .expect("issued");
        assert!(certs.ca.cert_pem.starts_with("-----BEGIN CERTIFICATE-----"));
        assert!(certs.router.key_pem.contains("PRIVATE KEY"));
        let names: Vec<_> = certs.clients.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["robot-r1", "supervisor"]);
        // Every key is its own.
        assert_ne!(certs.clients[0].key_pem, certs.clients[1].key_pem);
        assert!(Certificates::issue(&[], &[]).is_err());
    }
}
