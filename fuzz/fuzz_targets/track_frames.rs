//! A Track stream's frames from arbitrary bytes: each frame is a 2-byte little-endian length
//! and that many bytes of `TrackRequest` protobuf; decoded, then answered by one session in
//! turn (0.4 s apart), with its idle sweep between them, as the server does.

#![no_main]

use libfuzzer_sys::fuzz_target;
use prost::Message;
use tpose::server::session::Session;
use tpose_api as api;

fuzz_target!(|data: &[u8]| {
    let mut session = Session::new(tpose_fuzz::state());
    let start = tokio::time::Instant::now();
    let mut rest = data;
    let mut i = 0u32;
    while rest.len() >= 2 && i < 16 {
        let n = usize::from(u16::from_le_bytes([rest[0], rest[1]])).min(rest.len() - 2);
        let (frame, tail) = rest[2..].split_at(n);
        rest = tail;
        let Ok(req) = api::TrackRequest::decode(frame) else {
            continue;
        };
        let now = start + std::time::Duration::from_millis(400 * u64::from(i));
        let poses = req.poses.len();
        // Every few frames one is taken in without a rollout, as under backlog.
        let resp = session.process(req, now, i % 3 != 2);
        tpose_fuzz::check_answer(poses, &resp);
        session.expire_idle(now);
        i += 1;
    }
});
