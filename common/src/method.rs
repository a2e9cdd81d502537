//! The learning methods as the rest of the system sees them: one [`MethodSpec`] each in
//! [`SPECS`], saying what its acting policies see, how they act, and its names. The learning
//! core builds each method's networks and update (`learning::methods`, one file each, and
//! one registry entry there); everything else asks the spec and never matches on the
//! method (`docs/extending.md`).

use crate::policy::{Head, Inputs};
use serde::{Deserialize, Serialize};

/// The learning methods (`docs/algorithms.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum Method {
    /// SAC v2 with automatic temperature; policy input s.
    Sac,
    /// SAC on (s, z) (appendix D.4).
    SacZ,
    /// SAC with DIAYN's continuous skills and pseudo-reward; input (s, k).
    Diayn,
    /// DIAYN on (s, z, k).
    DiaynZ,
    /// EBE-AC: pi_s(a|s) deployed, pi_z(a|s,z) explores with a bounded information bonus.
    EbeAc,
    /// EBE-AC with DIAYN skills for both policies.
    EbeAcDiayn,
    /// TD3 (Fujimoto et al. 2018): a deterministic policy, twin critics, target policy
    /// smoothing, delayed policy updates; policy input s.
    Td3,
}

/// What the system outside the learning core knows of a method.
#[derive(Debug)]
pub struct MethodSpec {
    pub method: Method,
    /// Its name in configs (`algo.method`), run names and tables.
    pub name: &'static str,
    /// Its name in the paper (and in legends).
    pub paper_name: &'static str,
    /// The acting policies, the deployed one first (EBE-AC: pi_s, then pi_z), and what
    /// each sees. A second policy is EBE-AC's heuristic pi_z, chosen with probability
    /// epsilon.
    pub policies: &'static [Inputs],
    /// Whether episodes carry a DIAYN skill k.
    pub skills: bool,
    /// The acting policies' output head: what they output and how an action is drawn.
    pub head: Head,
}

impl MethodSpec {
    /// Whether the method has EBE-AC's heuristic policy pi_z besides the deployed one.
    pub fn has_heuristic(&self) -> bool {
        self.policies.len() > 1
    }
}

const S: Inputs = Inputs {
    z: false,
    skill: false,
};
const SZ: Inputs = Inputs {
    z: true,
    skill: false,
};
const SK: Inputs = Inputs {
    z: false,
    skill: true,
};
const SZK: Inputs = Inputs {
    z: true,
    skill: true,
};

/// Every method's spec: the registry.
pub const SPECS: &[MethodSpec] = &[
    MethodSpec {
        method: Method::Sac,
        name: "sac",
        paper_name: "SAC",
        policies: &[S],
        skills: false,
        head: Head::SquashedGaussian,
    },
    MethodSpec {
        method: Method::SacZ,
        name: "sac_z",
        paper_name: "SAC+z",
        policies: &[SZ],
        skills: false,
        head: Head::SquashedGaussian,
    },
    MethodSpec {
        method: Method::Diayn,
        name: "diayn",
        paper_name: "DIAYN",
        policies: &[SK],
        skills: true,
        head: Head::SquashedGaussian,
    },
    MethodSpec {
        method: Method::DiaynZ,
        name: "diayn_z",
        paper_name: "DIAYN+z",
        policies: &[SZK],
        skills: true,
        head: Head::SquashedGaussian,
    },
    MethodSpec {
        method: Method::EbeAc,
        name: "ebe_ac",
        paper_name: "EBE-AC",
        policies: &[S, SZ],
        skills: false,
        head: Head::SquashedGaussian,
    },
    MethodSpec {
        method: Method::EbeAcDiayn,
        name: "ebe_ac_diayn",
        paper_name: "EBE-AC+DIAYN",
        policies: &[SK, SZK],
        skills: true,
        head: Head::SquashedGaussian,
    },
    MethodSpec {
        method: Method::Td3,
        name: "td3",
        paper_name: "TD3",
        policies: &[S],
        skills: false,
        // Exploration noise N(0, 0.1^2) on the action, as in the TD3 paper.
        head: Head::Deterministic { noise: 0.1 },
    },
];

impl Method {
    /// This method's spec.
    pub fn spec(self) -> &'static MethodSpec {
        SPECS
            .iter()
            .find(|s| s.method == self)
            .expect("every method has a spec in SPECS")
    }

    /// Its name in configs.
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The method named `name` in configs.
    pub fn from_name(name: &str) -> Option<Self> {
        SPECS.iter().find(|s| s.name == name).map(|s| s.method)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_has_one_spec_whose_name_is_its_config_name() {
        use clap::ValueEnum;
        for &m in Method::value_variants() {
            assert_eq!(SPECS.iter().filter(|s| s.method == m).count(), 1, "{m:?}");
            let toml = format!("m = {:?}", m.name());
            #[derive(Deserialize)]
            struct T {
                m: Method,
            }
            let parsed: T = toml::from_str(&toml).unwrap();
            assert_eq!(parsed.m, m, "{toml}");
            assert_eq!(Method::from_name(m.name()), Some(m));
        }
    }
}
