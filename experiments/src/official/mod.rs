//! The official release's weights here: `s2a import-official` ([`import`]) turns its checkpoint
//! into runs of our layout, and `s2a forward` ([`forward`]) runs one network of any run on
//! arrays, which is how the parity tests hold each module against the official forward pass.

pub mod forward;
pub mod import;
