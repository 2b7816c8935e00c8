//! The generated `tpose.v1` protobuf types and gRPC service (from `proto/tpose/v1/tpose.proto`),
//! and the file descriptor set that server reflection serves.
#![forbid(unsafe_code)]
#![allow(missing_docs, clippy::all, missing_debug_implementations)]

tonic::include_proto!("tpose.v1");

/// The encoded `FileDescriptorSet` of the API, for reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("tpose_descriptor");
