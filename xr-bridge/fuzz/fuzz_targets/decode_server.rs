//! The reference client's decoder of server messages: never a panic on any bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use spirit_xr_bridge::protocol::decode_server;

fuzz_target!(|data: &[u8]| {
    let _ = decode_server(data);
});
