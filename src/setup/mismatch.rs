//! `plant.mismatch`: how each arm's simulated plant differs from `[arm]`, one relative
//! half-width per parameter, and the rule that keeps every drawn arm physical.

use serde::{Deserialize, Serialize};

/// `plant.mismatch`: each arm's plant parameter `x` is `x · (1 + U(−p, p))` with its own `p`
/// (0 ≤ p < 1, 1 = 100%), drawn from (seed, arm) in the order m1, m2, l1, l2, lc1, lc2, i1, i2,
/// g (a draw is made for every parameter, perturbed or not, so that each parameter's draw does
/// not depend on which others are perturbed). The rule that keeps the arm physical: each centre
/// of mass is capped at its drawn link length, `lc = min(lc · (1 + u), l)` (lc ≤ l, as
/// validation asks); masses, lengths and inertias stay > 0 because p < 1.
///
/// In TOML, a number (`plant.mismatch = 0.3`) perturbs every parameter but g (which is left
/// alone unless asked: `plant.mismatch.g`); a table (`[plant.mismatch]`, `m2 = 0.3`) perturbs
/// the parameters it names, the others 0. It is written back as a number when it is one, else as
/// the full table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MismatchTable {
    /// Link masses, relative.
    pub m1: f64,
    pub m2: f64,
    /// Link lengths, relative.
    pub l1: f64,
    pub l2: f64,
    /// Joint-to-centre-of-mass distances, relative (then capped at the drawn length).
    pub lc1: f64,
    pub lc2: f64,
    /// Inertias, relative.
    pub i1: f64,
    pub i2: f64,
    /// Gravity, relative (0 unless named).
    pub g: f64,
}

/// `plant.mismatch` (see [`MismatchTable`]): one `p` per plant parameter.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mismatch(pub MismatchTable);

impl Mismatch {
    /// The parameters in their draw order (the order of `ArmParams`).
    pub const KEYS: [&'static str; 9] = ["m1", "m2", "l1", "l2", "lc1", "lc2", "i1", "i2", "g"];

    /// `plant.mismatch = p`: every parameter but g.
    pub fn all(p: f64) -> Mismatch {
        Mismatch(MismatchTable {
            m1: p,
            m2: p,
            l1: p,
            l2: p,
            lc1: p,
            lc2: p,
            i1: p,
            i2: p,
            g: 0.0,
        })
    }

    /// Each parameter's p, in [`Mismatch::KEYS`] order.
    pub fn values(&self) -> [f64; 9] {
        let t = &self.0;
        [t.m1, t.m2, t.l1, t.l2, t.lc1, t.lc2, t.i1, t.i2, t.g]
    }

    /// The number this is when it is one (every parameter but g the same, g 0).
    pub fn scalar(&self) -> Option<f64> {
        let v = self.values();
        (v[..8].iter().all(|x| x.to_bits() == v[0].to_bits()) && v[8] == 0.0).then_some(v[0])
    }

    /// Whether no parameter is perturbed.
    pub fn is_zero(&self) -> bool {
        self.values().iter().all(|x| *x == 0.0)
    }

    /// The largest p over the masses, lengths and inertias (g aside).
    pub fn max_body(&self) -> f64 {
        self.values()[..8].iter().copied().fold(0.0, f64::max)
    }

    /// The full table (every key), as the schema lists it and as a `plant.mismatch.KEY` write
    /// turns a number into.
    pub fn to_table(&self) -> toml::Table {
        toml::Table::try_from(self.0).expect("mismatch serialises")
    }

    /// The rule in words, for `validate`.
    pub fn describe(&self) -> String {
        if self.is_zero() {
            return "plant.mismatch: 0 (every arm simulates the [arm] plant)".into();
        }
        let parts: Vec<String> = Self::KEYS
            .iter()
            .zip(self.values())
            .filter(|(_, p)| *p != 0.0)
            .map(|(k, p)| format!("{k} ±{}%", p * 100.0))
            .collect();
        let g = if self.0.g == 0.0 {
            "; g unperturbed"
        } else {
            ""
        };
        format!(
            "plant.mismatch: per arm, x·(1 + U(−p, p)) for {}{g}; then lc = min(lc, l) of the arm's drawn l (the centre of mass stays on the link)",
            parts.join(", ")
        )
    }
}

impl Serialize for Mismatch {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.scalar() {
            Some(p) => s.serialize_f64(p),
            None => self.0.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for Mismatch {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Mismatch;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a table of m1, m2, l1, l2, lc1, lc2, i1, i2, g")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Mismatch, E> {
                Ok(Mismatch::all(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Mismatch, E> {
                Ok(Mismatch::all(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Mismatch, E> {
                Ok(Mismatch::all(v as f64))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, m: A) -> Result<Mismatch, A::Error> {
                let de = serde::de::value::MapAccessDeserializer::new(m);
                Ok(Mismatch(MismatchTable::deserialize(de)?))
            }
        }
        d.deserialize_any(V)
    }
}
