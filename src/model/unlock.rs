//! Which prismatic axes are unlocked (driven): any subset of chains {1, 2, 3}.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
pub struct UnlockSet(u8);

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UnlockSetError {
    #[error("unlock set: `{0}` is not a chain number; expected a list of 1, 2, 3 such as `1,3`")]
    NotAChain(String),
    #[error("unlock set: chain {0} is listed twice")]
    Repeated(u8),
}

impl UnlockSet {
    pub const NONE: UnlockSet = UnlockSet(0);
    pub const ALL: UnlockSet = UnlockSet(0b111);

    /// From 1-based chain numbers; each in 1..=3.
    pub fn from_chains(chains: &[u8]) -> Result<UnlockSet, UnlockSetError> {
        let mut bits = 0u8;
        for &c in chains {
            if !(1..=3).contains(&c) {
                return Err(UnlockSetError::NotAChain(c.to_string()));
            }
            if bits & (1 << (c - 1)) != 0 {
                return Err(UnlockSetError::Repeated(c));
            }
            bits |= 1 << (c - 1);
        }
        Ok(UnlockSet(bits))
    }

    /// Every one of the eight subsets, in order of size then chain numbers.
    pub fn all_subsets() -> [UnlockSet; 8] {
        [0b000, 0b001, 0b010, 0b100, 0b011, 0b101, 0b110, 0b111].map(UnlockSet)
    }

    pub fn contains(&self, chain: usize) -> bool {
        (1..=3).contains(&chain) && self.0 & (1 << (chain - 1)) != 0
    }
    pub fn len(&self) -> usize {
        self.0.count_ones() as usize
    }
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }
    /// 1-based chain numbers in increasing order.
    pub fn chains(&self) -> impl Iterator<Item = usize> + '_ {
        (1..=3).filter(|&c| self.contains(c))
    }
    pub fn to_vec(&self) -> Vec<u8> {
        self.chains().map(|c| c as u8).collect()
    }
    pub fn with(self, chain: usize, unlocked: bool) -> UnlockSet {
        if !(1..=3).contains(&chain) {
            return self;
        }
        let bit = 1 << (chain - 1);
        UnlockSet(if unlocked {
            self.0 | bit
        } else {
            self.0 & !bit
        })
    }

    /// The machine's name: 3RRR, PRRR+2RRR, 2PRRR+RRR, 3PRRR; with the axes named where they
    /// are not the paper's (chains 1, then 1-2): "PRRR+2RRR (axis 3)".
    pub fn machine_name(&self) -> String {
        let base = match self.len() {
            0 => "3RRR",
            1 => "PRRR+2RRR",
            2 => "2PRRR+RRR",
            _ => "3PRRR",
        };
        let paper = matches!(self.0, 0b000 | 0b001 | 0b011 | 0b111);
        if paper {
            base.to_string()
        } else {
            let axes: Vec<String> = self.chains().map(|c| c.to_string()).collect();
            let word = if axes.len() == 1 { "axis" } else { "axes" };
            format!("{base} ({word} {})", axes.join(","))
        }
    }
}

impl fmt::Display for UnlockSet {
    /// `{1,3}`
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let axes: Vec<String> = self.chains().map(|c| c.to_string()).collect();
        write!(f, "{{{}}}", axes.join(","))
    }
}

impl FromStr for UnlockSet {
    type Err = UnlockSetError;
    /// `1,3`, `{1,3}`, `` or `none` (nothing unlocked), `all`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s
            .trim()
            .trim_start_matches('{')
            .trim_end_matches('}')
            .trim();
        if s.is_empty() || s.eq_ignore_ascii_case("none") {
            return Ok(UnlockSet::NONE);
        }
        if s.eq_ignore_ascii_case("all") {
            return Ok(UnlockSet::ALL);
        }
        let mut chains = Vec::new();
        for part in s.split(',') {
            let p = part.trim();
            let c: u8 = p
                .parse()
                .map_err(|_| UnlockSetError::NotAChain(p.to_string()))?;
            chains.push(c);
        }
        UnlockSet::from_chains(&chains)
    }
}

impl Serialize for UnlockSet {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_vec().serialize(s)
    }
}

impl<'de> Deserialize<'de> for UnlockSet {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<u8>::deserialize(d)?;
        UnlockSet::from_chains(&v).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lists_and_names_machines() {
        assert_eq!("".parse::<UnlockSet>().unwrap().machine_name(), "3RRR");
        assert_eq!(
            "1".parse::<UnlockSet>().unwrap().machine_name(),
            "PRRR+2RRR"
        );
        assert_eq!(
            "1,2".parse::<UnlockSet>().unwrap().machine_name(),
            "2PRRR+RRR"
        );
        assert_eq!(
            "{1,2,3}".parse::<UnlockSet>().unwrap().machine_name(),
            "3PRRR"
        );
        assert_eq!(
            "3".parse::<UnlockSet>().unwrap().machine_name(),
            "PRRR+2RRR (axis 3)"
        );
        assert_eq!(
            "1,3".parse::<UnlockSet>().unwrap().machine_name(),
            "2PRRR+RRR (axes 1,3)"
        );
        assert_eq!("3,1".parse::<UnlockSet>().unwrap().to_string(), "{1,3}");
    }

    #[test]
    fn rejects_bad_chain_numbers() {
        assert_eq!(
            "4".parse::<UnlockSet>(),
            Err(UnlockSetError::NotAChain("4".into()))
        );
        assert_eq!(
            "1,x".parse::<UnlockSet>(),
            Err(UnlockSetError::NotAChain("x".into()))
        );
        assert_eq!("1,1".parse::<UnlockSet>(), Err(UnlockSetError::Repeated(1)));
    }
}
