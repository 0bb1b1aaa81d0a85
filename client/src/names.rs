//! Service names: everything of one camera lives under `<namespace>/<camera>/`.

use std::fmt;

/// The names of one camera's services.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    /// Root of all names, `placed` by default.
    pub namespace: String,
    /// The camera (one daemon per camera).
    pub camera: String,
}

/// A namespace or camera name that cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("bad service name part {part:?}: {why}")]
pub struct NameError {
    /// The offending part.
    pub part: String,
    /// Why.
    pub why: &'static str,
}

fn check(part: &str) -> Result<(), NameError> {
    let bad = |why| {
        Err(NameError {
            part: part.to_string(),
            why,
        })
    };
    if part.is_empty() {
        return bad("empty");
    }
    if part.len() > 64 {
        return bad("longer than 64 bytes");
    }
    if !part
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.' | b'/'))
    {
        return bad("only ASCII letters, digits and _ - . / are allowed");
    }
    if part.starts_with('/') || part.ends_with('/') || part.contains("//") {
        return bad("no leading, trailing or double '/'");
    }
    Ok(())
}

impl ServiceNames {
    /// Names under `namespace/camera`, checked.
    pub fn new(namespace: &str, camera: &str) -> Result<ServiceNames, NameError> {
        check(namespace)?;
        check(camera)?;
        Ok(ServiceNames {
            namespace: namespace.to_string(),
            camera: camera.to_string(),
        })
    }

    fn name(&self, leaf: &str) -> String {
        format!("{}/{}/{}", self.namespace, self.camera, leaf)
    }

    /// Frames from the camera driver (`[u8]` pixels + [`FrameHeader`](crate::FrameHeader)).
    pub fn frames(&self) -> String {
        self.name("frames")
    }

    /// Localisation events ([`Localisation`](crate::Localisation)).
    pub fn localisation(&self) -> String {
        self.name("localisation")
    }

    /// Results ([`Detections`](crate::Detections)).
    pub fn detections(&self) -> String {
        self.name("detections")
    }

    /// Counters ([`Stats`](crate::Stats)).
    pub fn stats(&self) -> String {
        self.name("stats")
    }
}

impl Default for ServiceNames {
    fn default() -> ServiceNames {
        ServiceNames {
            namespace: "placed".into(),
            camera: "cam0".into(),
        }
    }
}

impl fmt::Display for ServiceNames {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.namespace, self.camera)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_their_checks() {
        let n = ServiceNames::new("placed", "front").unwrap();
        assert_eq!(n.frames(), "placed/front/frames");
        assert_eq!(n.localisation(), "placed/front/localisation");
        assert_eq!(n.detections(), "placed/front/detections");
        assert_eq!(n.stats(), "placed/front/stats");
        assert!(ServiceNames::new("", "a").is_err());
        assert!(ServiceNames::new("a", "b c").is_err());
        assert!(ServiceNames::new("/a", "b").is_err());
        assert!(ServiceNames::new("a//b", "c").is_err());
        assert!(ServiceNames::new("site/robot1", "cam0").is_ok());
    }
}
