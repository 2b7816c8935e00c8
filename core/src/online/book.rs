//! The online state of every scope (a client, or a site pooling clients) and model version:
//! cells keyed by (rollout mode, predicted step, speed class). Bounded: at most `max_scopes`
//! scopes (the least recently used is evicted), [`MAX_VERSIONS`] versions a scope (the
//! oldest is dropped: a new version starts from its own fitted radii) and [`MAX_CELLS`]
//! cells a version (past it a cell serves the fitted radii and learns nothing). A snapshot
//! serialises it for a restart of the same versions.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::cell::{Cell, Served};
use super::pending::{Outcome, Pending};
use super::{ModeKind, OnlineConfig};
use crate::error::{Error, Result};

/// Model versions a scope keeps state of: the serving one and the one before (a rollback finds
/// its state).
pub const MAX_VERSIONS: usize = 2;
/// Cells a scope keeps per model version: modes × steps × speed classes.
pub const MAX_CELLS: usize = 3 * 64 * 8;
/// The class of a step's pooled cell: the share of the scale every speed class has in common
/// (learnt from all of them, so a new site's common widening is found six times as fast),
/// times the class's own residual cell.
pub const POOLED_CLASS: u8 = u8::MAX;
/// The snapshot format this code writes and reads.
pub const SNAPSHOT_FORMAT: u32 = 1;

/// What `key`'s cell serves (a fresh cell's prior if it is not made), its scales times its
/// step's pooled cell's within the bounds.
fn step_served(cfg: &OnlineConfig, cells: Option<&HashMap<CellKey, Cell>>, key: CellKey) -> Served {
    let at = |class| cells.and_then(|c| c.get(&CellKey { class, ..key }));
    let mut served = at(key.class).map_or_else(|| Cell::new(cfg).served(), Cell::served);
    if let Some(pooled) = at(POOLED_CLASS) {
        for (s, p) in served.scale.iter_mut().zip(pooled.served().scale) {
            *s = (*s * p).clamp(cfg.min_scale, cfg.max_scale);
        }
    }
    served
}

/// Where a cell sits within a scope's model version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct CellKey {
    pub mode: ModeKind,
    pub step: u16,
    pub class: u8,
}

#[derive(Debug, Clone, Default)]
struct Scope {
    /// Newest first.
    versions: VecDeque<(Arc<str>, HashMap<CellKey, Cell>)>,
    used: u64,
}

/// Every scope's cells.
#[derive(Debug, Clone)]
pub struct OnlineBook {
    cfg: OnlineConfig,
    max_scopes: usize,
    scopes: HashMap<Arc<str>, Scope>,
    tick: u64,
    evicted: u64,
}

impl OnlineBook {
    pub fn new(cfg: OnlineConfig, max_scopes: usize) -> Self {
        OnlineBook {
            cfg,
            max_scopes: max_scopes.max(1),
            scopes: HashMap::new(),
            tick: 0,
            evicted: 0,
        }
    }

    pub fn config(&self) -> &OnlineConfig {
        &self.cfg
    }

    /// Scopes held, and scopes evicted since start.
    pub fn len(&self) -> usize {
        self.scopes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.scopes.is_empty()
    }

    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    /// What `scope` serves for a prediction of `steps` steps of `version` in `mode` and speed
    /// class `class`: its cells' state, or the prior of a cell not yet made. Reads only.
    pub fn served(
        &self,
        scope: &str,
        version: &str,
        (mode, class): (ModeKind, u8),
        steps: usize,
    ) -> Vec<Served> {
        let cells = self
            .scopes
            .get(scope)
            .and_then(|s| s.versions.iter().find(|(v, _)| &**v == version))
            .map(|(_, c)| c);
        (0..steps)
            .map(|h| {
                let step = h.min(u16::MAX as usize) as u16;
                step_served(&self.cfg, cells, CellKey { mode, step, class })
            })
            .collect()
    }

    /// Learns from `outcome` of `pending`, a prediction served to `scope`.
    pub fn learn(&mut self, scope: &str, pending: &Pending, outcome: &Outcome) {
        self.learn_at(
            scope,
            &pending.version,
            (pending.mode, pending.class),
            outcome,
        );
    }

    /// [`OnlineBook::learn`] from the parts of a prediction it needs: its model version, rollout
    /// mode and speed class.
    pub fn learn_at(
        &mut self,
        scope: &str,
        version: &Arc<str>,
        (mode, class): (ModeKind, u8),
        outcome: &Outcome,
    ) {
        let cfg = self.cfg;
        let key = CellKey {
            mode,
            step: outcome.step.min(u16::MAX as usize) as u16,
            class,
        };
        let Some(cells) = self.version_cells(scope, version) else {
            return;
        };
        let pooled = CellKey {
            class: POOLED_CLASS,
            ..key
        };
        // What the step would serve now, before this outcome moves it: the class cell
        // judges it (Cell::update_scales_judged).
        let judged = step_served(&cfg, Some(cells), key).scale;
        for (key, whole) in [(pooled, false), (key, true)] {
            if !cells.contains_key(&key) && cells.len() < MAX_CELLS {
                cells.insert(key, Cell::new(&cfg));
            }
            if let Some(c) = cells.get_mut(&key) {
                if whole {
                    c.update(outcome, &cfg, judged);
                } else {
                    c.update_scales(outcome, &cfg);
                }
            }
        }
    }

    /// The cells of `scope`'s `version`, made (and the scope's oldest version or the least
    /// recently used scope dropped) as needed. None for a version older than those kept.
    fn version_cells(
        &mut self,
        scope: &str,
        version: &Arc<str>,
    ) -> Option<&mut HashMap<CellKey, Cell>> {
        self.tick += 1;
        if !self.scopes.contains_key(scope) {
            if self.scopes.len() >= self.max_scopes
                && let Some(old) = self
                    .scopes
                    .iter()
                    .min_by_key(|(_, s)| s.used)
                    .map(|(k, _)| k.clone())
            {
                self.scopes.remove(&old);
                self.evicted += 1;
            }
            self.scopes.insert(scope.into(), Scope::default());
        }
        let s = self.scopes.get_mut(scope)?;
        s.used = self.tick;
        let at = match s.versions.iter().position(|(v, _)| v == version) {
            Some(i) => i,
            None => {
                s.versions.push_front((version.clone(), HashMap::new()));
                s.versions.truncate(MAX_VERSIONS);
                0
            }
        };
        s.versions.get_mut(at).map(|(_, c)| c)
    }

    /// The state of `scope` (every scope: None), for reading.
    pub fn snapshot(&self, scope: Option<&str>) -> Snapshot {
        let mut scopes: Vec<ScopeSnapshot> = self
            .scopes
            .iter()
            .filter(|(k, _)| scope.is_none_or(|s| s == &***k))
            .map(|(k, s)| ScopeSnapshot {
                scope: k.to_string(),
                versions: s
                    .versions
                    .iter()
                    .map(|(v, cells)| {
                        let mut cells: Vec<CellEntry> = cells
                            .iter()
                            .map(|(key, cell)| CellEntry {
                                key: *key,
                                cell: cell.clone(),
                            })
                            .collect();
                        cells.sort_by_key(|c| c.key);
                        VersionSnapshot {
                            version: v.to_string(),
                            cells,
                        }
                    })
                    .collect(),
            })
            .collect();
        scopes.sort_by(|a, b| a.scope.cmp(&b.scope));
        Snapshot {
            format: SNAPSHOT_FORMAT,
            scopes,
        }
    }

    /// A book holding `snap`'s state (as the bounds allow), checked cell by cell.
    pub fn restore(cfg: OnlineConfig, max_scopes: usize, snap: Snapshot) -> Result<Self> {
        if snap.format != SNAPSHOT_FORMAT {
            return Err(Error::InvalidArgument(format!(
                "online state format {} (this server reads {SNAPSHOT_FORMAT})",
                snap.format
            )));
        }
        let mut book = OnlineBook::new(cfg, max_scopes);
        for s in snap.scopes.into_iter().take(book.max_scopes) {
            let mut scope = Scope::default();
            for v in s.versions.into_iter().take(MAX_VERSIONS) {
                let mut cells = HashMap::new();
                for e in v.cells.into_iter().take(MAX_CELLS) {
                    if !e.cell.sane(&cfg) {
                        return Err(Error::InvalidArgument(format!(
                            "online state: scope `{}` version {} step {}: a cell out of its \
                             bounds",
                            s.scope, v.version, e.key.step
                        )));
                    }
                    cells.insert(e.key, e.cell);
                }
                scope.versions.push_back((v.version.into(), cells));
            }
            book.scopes.insert(s.scope.into(), scope);
        }
        Ok(book)
    }
}

/// A serialisable copy of the state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Snapshot {
    pub format: u32,
    pub scopes: Vec<ScopeSnapshot>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScopeSnapshot {
    pub scope: String,
    /// Newest first.
    pub versions: Vec<VersionSnapshot>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VersionSnapshot {
    pub version: String,
    pub cells: Vec<CellEntry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellEntry {
    #[serde(flatten)]
    pub key: CellKey,
    #[serde(flatten)]
    pub cell: Cell,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Two speed classes whose truths spread 0.5 and 2.5 times as wide as the model thinks,
    /// each outcome learnt 24 predictions late: each class's share inside its served regions
    /// reaches the levels, the step's pooled scale and the classes' own between them.
    #[test]
    fn each_speed_class_reaches_the_levels_with_late_outcomes() {
        let cfg = OnlineConfig::default();
        let mut book = OnlineBook::new(cfg, 4);
        let version: Arc<str> = "v".into();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let spreads = [0.5, 2.5];
        // The 39.3 % and 86.5 % radii of a 2-D standard normal.
        let fitted = [1.0, 2.0];
        let mut late = VecDeque::new();
        let (mut inside, mut counted) = ([[0u32; 2]; 2], [0u32; 2]);
        for i in 0..40_000usize {
            let class = (i % 2) as u8;
            let served = book.served("a", &version, (ModeKind::Sampled, class), 1)[0];
            // |z| of a 2-D normal of this spread: Rayleigh.
            let u: f64 = rng.random::<f64>().max(1e-300);
            let distance = spreads[usize::from(class)] * (-2.0 * u.ln()).sqrt();
            let outcome = Outcome {
                step: 0,
                truth: [0.0; 2],
                served: [0.0; 2],
                means: [[0.0; 2]; 3],
                distance,
                fitted,
                scale: served.scale,
                errors: [0.0; 4],
                unit_area: 1.0,
                shadow: None,
            };
            late.push_back((class, outcome));
            if late.len() > 24
                && let Some((c, o)) = late.pop_front()
            {
                book.learn_at("a", &version, (ModeKind::Sampled, c), &o);
                if i >= 20_000 {
                    let c = usize::from(c);
                    counted[c] += 1;
                    for (k, n) in inside[c].iter_mut().enumerate() {
                        *n += u32::from(o.inside(k));
                    }
                }
            }
        }
        for (c, inside) in inside.iter().enumerate() {
            for (k, level) in cfg.levels().into_iter().enumerate() {
                let share = f64::from(inside[k]) / f64::from(counted[c]);
                assert!(
                    (share - level).abs() < 0.02,
                    "class {c}, region {k}: {share} against {level}"
                );
            }
        }
    }
}
