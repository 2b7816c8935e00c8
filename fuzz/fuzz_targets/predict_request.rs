//! A `PredictRequest` from arbitrary bytes, through what the Predict handler does: decoded,
//! turned into its frame, the frame checked, then answered by a session of its own.

#![no_main]

use libfuzzer_sys::fuzz_target;
use prost::Message;
use tpose::server::session::Session;
use tpose::server::validate::predict_as_frame;
use tpose_api as api;

fuzz_target!(|data: &[u8]| {
    let Ok(req) = api::PredictRequest::decode(data) else {
        return;
    };
    let Ok(frame) = predict_as_frame(req) else {
        return;
    };
    let mut session = Session::new(tpose_fuzz::state());
    if session.check(&frame).is_err() {
        return;
    }
    let resp = session.process(frame, tokio::time::Instant::now(), true);
    tpose_fuzz::check_answer(1, &resp);
});
