//! The stable field-spec hash: FNV-1a (64 bit) over a canonical, versioned byte encoding.
//! `std::hash` is not used because its output may change between builds and Rust versions.

use crate::FieldSpec;

/// The FNV-1a offset basis, the start value of [`fnv1a`].
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a (64 bit) of `bytes`, continuing from `h` (start with [`FNV_OFFSET`]): a stable hash
/// for cache keys and ids (the same in every build, unlike `std::hash`).
#[must_use]
pub fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for &b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

struct Fnv(u64);

impl Fnv {
    fn bytes(&mut self, b: &[u8]) {
        self.0 = fnv1a(b, self.0);
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        // -0.0 and 0.0 describe the same range end.
        let v = if v == 0.0 { 0.0 } else { v };
        self.u64(v.to_bits());
    }
    fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.bytes(s.as_bytes());
    }
}

pub(crate) fn field_hash(spec: &FieldSpec) -> u64 {
    let mut h = Fnv(FNV_OFFSET);
    h.str("skillfield.field-spec.v1");
    h.str(spec.name());
    h.u64(spec.ndim() as u64);
    for d in spec.dims() {
        h.str(&d.name);
        h.f64(d.lo);
        h.f64(d.hi);
        h.u64(d.units as u64);
    }
    h.f64(spec.sigma());
    h.f64(spec.cutoff());
    h.0
}

#[cfg(test)]
mod tests {
    use crate::{Dim, FieldSpec};

    fn spec() -> FieldSpec {
        FieldSpec::new("hand", vec![Dim::new("x", -0.4, 0.3, 42)], 0.65, 0.01).unwrap()
    }

    #[test]
    fn hash_is_pinned() {
        // A golden value, cross-checked with an independent FNV-1a over the same byte layout
        // (Python). If this changes, specs hashed by older builds no longer match.
        assert_eq!(spec().stable_hash(), 0x6bc0_7646_780f_a0e3);
    }

    #[test]
    fn every_part_of_the_spec_changes_the_hash() {
        let base = spec().stable_hash();
        let variants = [
            FieldSpec::new("hand2", vec![Dim::new("x", -0.4, 0.3, 42)], 0.65, 0.01),
            FieldSpec::new("hand", vec![Dim::new("y", -0.4, 0.3, 42)], 0.65, 0.01),
            FieldSpec::new("hand", vec![Dim::new("x", -0.41, 0.3, 42)], 0.65, 0.01),
            FieldSpec::new("hand", vec![Dim::new("x", -0.4, 0.31, 42)], 0.65, 0.01),
            FieldSpec::new("hand", vec![Dim::new("x", -0.4, 0.3, 43)], 0.65, 0.01),
            FieldSpec::new("hand", vec![Dim::new("x", -0.4, 0.3, 42)], 0.66, 0.01),
            FieldSpec::new("hand", vec![Dim::new("x", -0.4, 0.3, 42)], 0.65, 0.02),
        ];
        for v in variants {
            assert_ne!(v.unwrap().stable_hash(), base);
        }
        assert_eq!(spec().clone().stable_hash(), base);
    }
}
