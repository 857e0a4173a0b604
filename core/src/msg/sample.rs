//! [`RawSample`]: one sample as it arrived (from zenoh, a recording or a test), before decoding.

/// One sample as it arrived: the key, the schema its encoding names, the bytes.
#[derive(Debug, Clone)]
pub struct RawSample {
    /// Full key expression.
    pub key: String,
    /// The protobuf schema from the encoding `application/protobuf;<schema>`, if it is one.
    pub schema: Option<String>,
    /// The bytes.
    pub payload: Vec<u8>,
    /// Receive time (ns, wall clock).
    pub received_ns: i64,
}

impl RawSample {
    /// The `<robot>` of this sample's key `spirit/<robot>/…`, or None outside spirit's key space.
    pub fn robot(&self) -> Option<&str> {
        super::split_key(&self.key).map(|(robot, _)| robot)
    }

    /// The topic suffix of this sample's key under `spirit/<robot>/` (DESIGN §4), or None for a
    /// key of another robot or outside spirit's key space.
    pub fn suffix(&self, robot: &str) -> Option<&str> {
        super::split_key(&self.key).and_then(|(r, suffix)| (r == robot).then_some(suffix))
    }
}
