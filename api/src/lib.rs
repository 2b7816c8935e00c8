//! The generated `tpose.v1` protobuf types (from `proto/tpose/v1/tpose.proto` and `log.proto`),
//! the gRPC client and server stubs (feature `grpc`, on by default), and the file descriptor set
//! that server reflection serves. Without `grpc` the crate is the messages alone (prost only).
#![forbid(unsafe_code)]
#![allow(missing_docs, clippy::all, missing_debug_implementations)]

include!(concat!(env!("OUT_DIR"), "/tpose.v1.rs"));

/// The encoded `FileDescriptorSet` of the API, for reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/tpose_descriptor.bin"));
