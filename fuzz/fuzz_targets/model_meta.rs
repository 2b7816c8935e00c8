//! A model file's metadata from arbitrary text: one `key=value` per line, read as the loader
//! reads an ONNX file's metadata properties. Whatever parses must check again after a round
//! trip through `to_props`.

#![no_main]

use std::collections::BTreeMap;

use libfuzzer_sys::fuzz_target;
use tpose_core::model::ModelMeta;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let props: BTreeMap<String, String> = text
        .lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let Ok(meta) = ModelMeta::from_props("fuzz.onnx", &props) else {
        return;
    };
    let again: BTreeMap<String, String> = meta
        .to_props()
        .unwrap_or_else(|e| panic!("parsed metadata does not write back: {e}"))
        .into_iter()
        .collect();
    let reread = ModelMeta::from_props("fuzz.onnx", &again);
    assert!(reread.is_ok(), "metadata that parsed does not parse again: {reread:?}");
});
