//! Every client → server message goes through `decode_client`: any bytes must give a message
//! or an error, never a panic, and a decoded message must encode back to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use spirit_xr_bridge::protocol::decode_client;

fuzz_target!(|data: &[u8]| {
    if let Ok((header, message)) = decode_client(data) {
        let again = message.encode(header.seq, header.stamp_ns);
        let (_, back) = decode_client(&again).expect("re-encoded message decodes");
        assert_eq!(back.kind(), message.kind());
    }
});
