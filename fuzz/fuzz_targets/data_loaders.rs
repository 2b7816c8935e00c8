//! Every data reader on arbitrary text: the same bytes read as each of the five formats on its
//! native grid (so a real file of any format seeds it). Whatever loads must be tracks of finite
//! poses at increasing times.

#![no_main]

use libfuzzer_sys::fuzz_target;
use tpose_core::data::{Format, LoadOptions, LoadReport, read_text};

const FORMATS: [Format; 5] = [
    Format::EthUcy,
    Format::Atc,
    Format::Trajnet,
    Format::LcasCsv,
    Format::Csv,
];

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let opts = LoadOptions::default();
    let path = std::path::Path::new("fuzz.txt");
    for format in FORMATS {
        let (mut report, mut tracks) = (LoadReport::default(), Vec::new());
        let dt = format.native_dt(None);
        if read_text(path, text, format, dt, &opts, &mut report, &mut tracks).is_err() {
            continue;
        }
        for t in &tracks {
            assert!(
                t.poses.iter().all(|p| [p.t, p.x, p.y, p.yaw].iter().all(|v| v.is_finite())),
                "{format:?}: a loaded pose is not finite"
            );
            assert!(
                t.poses.windows(2).all(|w| w[1].t > w[0].t),
                "{format:?}: times must increase"
            );
        }
    }
});
