//! The tfdqn policy runtime (filled by the runtime issue).
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(unsafe_code)]
