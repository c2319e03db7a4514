//! A deterministic slice of a sweep, so many processes (a Slurm array, a
//! Kubernetes Indexed Job, a Dask cluster) each run a part and `sweep
//! merge` puts the rows back together exactly.

/// The variable that gives a Kubernetes Indexed Job's shard count (the Job
/// sets `JOB_COMPLETION_INDEX` itself but not the count: set this to its
/// `completions`).
pub const SHARD_COUNT_VAR: &str = "TRIKEPILOT_SHARD_COUNT";

/// Shard `index` of `count`: the runs whose run index modulo `count` is
/// `index` (0-based), so every shard gets every class and mission alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    #[error("shard {0:?}: write K/N with 0 <= K < N (e.g. 0/4), or auto")]
    Syntax(String),
    #[error("--shard auto: none of SLURM_ARRAY_TASK_ID + SLURM_ARRAY_TASK_COUNT or JOB_COMPLETION_INDEX + {SHARD_COUNT_VAR} is set")]
    NoEnvironment,
    #[error("--shard auto: {var}={value:?} is not a whole number")]
    BadVariable { var: String, value: String },
    #[error("--shard auto: index {index} is not below the count {count}")]
    OutOfRange { index: u64, count: u64 },
}

impl Shard {
    pub fn contains(&self, run_index: u64) -> bool {
        run_index % self.count == self.index
    }

    /// Whether this is the whole sweep.
    pub fn is_whole(&self) -> bool {
        self.count == 1
    }

    /// `K/N`, or `auto` read from the environment through `var`.
    pub fn parse_with(s: &str, var: impl Fn(&str) -> Option<String>) -> Result<Shard, ShardError> {
        if s == "auto" {
            return Shard::from_env(var);
        }
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| ShardError::Syntax(s.into()))?;
        let (index, count) = match (k.trim().parse::<u64>(), n.trim().parse::<u64>()) {
            (Ok(k), Ok(n)) if n >= 1 && k < n => (k, n),
            _ => return Err(ShardError::Syntax(s.into())),
        };
        Ok(Shard { index, count })
    }

    /// From a Slurm job array (`SLURM_ARRAY_TASK_ID` less
    /// `SLURM_ARRAY_TASK_MIN` when set, of `SLURM_ARRAY_TASK_COUNT`) or a
    /// Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of `TRIKEPILOT_SHARD_COUNT`).
    pub fn from_env(var: impl Fn(&str) -> Option<String>) -> Result<Shard, ShardError> {
        let num = |name: &str| -> Result<Option<u64>, ShardError> {
            match var(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<u64>()
                    .map(Some)
                    .map_err(|_| ShardError::BadVariable {
                        var: name.into(),
                        value: v,
                    }),
            }
        };
        let (index, count) = if let (Some(id), Some(count)) =
            (num("SLURM_ARRAY_TASK_ID")?, num("SLURM_ARRAY_TASK_COUNT")?)
        {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            (id.saturating_sub(min), count)
        } else if let (Some(i), Some(n)) = (num("JOB_COMPLETION_INDEX")?, num(SHARD_COUNT_VAR)?) {
            (i, n)
        } else {
            return Err(ShardError::NoEnvironment);
        };
        if count == 0 || index >= count {
            return Err(ShardError::OutOfRange { index, count });
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn explicit_shards() {
        let s = Shard::parse_with("1/3", env(&[])).unwrap();
        assert_eq!(s, Shard { index: 1, count: 3 });
        let mine: Vec<u64> = (0..10).filter(|i| s.contains(*i)).collect();
        assert_eq!(mine, [1, 4, 7]);
        for bad in ["3/3", "1", "a/b", "0/0", "-1/2"] {
            assert!(Shard::parse_with(bad, env(&[])).is_err(), "{bad}");
        }
    }

    #[test]
    fn shards_cover_every_run_once() {
        for n in 1..6 {
            for i in 0..50u64 {
                let owners = (0..n)
                    .filter(|k| {
                        Shard {
                            index: *k,
                            count: n,
                        }
                        .contains(i)
                    })
                    .count();
                assert_eq!(owners, 1);
            }
        }
    }

    #[test]
    fn auto_from_slurm_and_kubernetes() {
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        assert_eq!(
            Shard::parse_with("auto", slurm).unwrap(),
            Shard { index: 4, count: 8 }
        );
        let k8s = env(&[
            ("JOB_COMPLETION_INDEX", "2"),
            ("TRIKEPILOT_SHARD_COUNT", "3"),
        ]);
        assert_eq!(
            Shard::parse_with("auto", k8s).unwrap(),
            Shard { index: 2, count: 3 }
        );
        assert_eq!(
            Shard::parse_with("auto", env(&[])),
            Err(ShardError::NoEnvironment)
        );
        let bad = env(&[
            ("JOB_COMPLETION_INDEX", "3"),
            ("TRIKEPILOT_SHARD_COUNT", "3"),
        ]);
        assert!(matches!(
            Shard::parse_with("auto", bad),
            Err(ShardError::OutOfRange { .. })
        ));
        let junk = env(&[
            ("JOB_COMPLETION_INDEX", "x"),
            ("TRIKEPILOT_SHARD_COUNT", "3"),
        ]);
        assert!(matches!(
            Shard::parse_with("auto", junk),
            Err(ShardError::BadVariable { .. })
        ));
    }
}
