//! The models compiled into the binary: the server starts on them from any folder, from
//! `cargo install` or from a copied binary, with no files beside it. A configured `path` takes
//! precedence (`[[models]] name = "default" path = "…"`).

/// Name and ONNX bytes of every built-in model (the committed `models/*.onnx` at build time).
pub const BUILTIN: &[(&str, &[u8])] = &[
    ("default", include_bytes!("../../models/default.onnx")),
    ("default-l3", include_bytes!("../../models/default-l3.onnx")),
];

/// The bytes of the built-in model `name`.
pub fn builtin(name: &str) -> Option<&'static [u8]> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, b)| *b)
}

/// The built-in models' names, for messages.
pub fn names() -> String {
    BUILTIN
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}
