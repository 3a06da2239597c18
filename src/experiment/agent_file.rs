//! A trained agent on disk: its tensors in a safetensors file whose header metadata holds
//! everything needed to rebuild it (maces version, layout version, family, the resolved
//! variant with its agent and env config, the spaces, counters, seeds) and a checksum.
//!
//! Invariant: [`AgentFile::read`] gives back exactly what [`AgentFile::write`] wrote, or one
//! error naming the file and what is wrong (not a file, truncated, damaged, another layout
//! version, not a maces agent); it never loads a damaged file.

use super::config::Variant;
use crate::agent::{AgentSeeds, Tensor, TensorData, Tensors};
use crate::env::Space;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The version of the metadata and tensor layout this maces writes and reads.
pub const LAYOUT_VERSION: &str = "1";

/// Largest agent file read (a Nature CNN is about 7 MB; a full Q table of 1e8 entries 800 MB).
pub const MAX_FILE_BYTES: u64 = 4 << 30;

/// Why an agent file cannot be written or read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {what}", path.display())]
pub struct AgentFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub what: String,
}

/// What an agent file says about its agent.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentMeta {
    /// maces version that wrote it.
    pub maces_version: String,
    /// Experiment name.
    pub experiment: String,
    /// Experiment seed.
    pub experiment_seed: u64,
    /// The resolved variant (agent settings, env, goal, sharing).
    pub variant: Variant,
    /// Trial index.
    pub trial: usize,
    /// Agent index within the trial.
    pub agent: usize,
    /// `final`, `best` or `ep<N>`.
    pub tag: String,
    /// Episodes played when saved.
    pub episodes: usize,
    /// Env steps taken when saved.
    pub steps: u64,
    /// Updates made when saved.
    pub updates: u64,
    /// The agent's seeds.
    pub seeds: AgentSeeds,
    /// Observation space, as [`space_text`] writes it.
    pub observation_space: String,
    /// Action space as the learner sees it, as [`space_text`] writes it.
    pub action_space: String,
    /// Mean reward of the goal's window when saved (`None` before a full window).
    pub window_mean: Option<f64>,
}

/// A saved agent: its metadata and tensors.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentFile {
    /// What the header says.
    pub meta: AgentMeta,
    /// The learner's tensors.
    pub tensors: Tensors,
}

/// A space as the metadata writes it: `Discrete(n)` or `Box([shape])`.
pub fn space_text(s: &Space) -> String {
    match s {
        Space::Discrete(n) => format!("Discrete({n})"),
        Space::Box { shape, .. } => format!("Box({shape:?})"),
    }
}

/// CRC-32 over every tensor's name, shape and bytes, in name order.
fn checksum<'a>(tensors: impl Iterator<Item = (&'a str, &'a [usize], &'a [u8])>) -> u32 {
    let mut all: Vec<_> = tensors.collect();
    all.sort_by(|a, b| a.0.cmp(b.0));
    let mut h = crc32fast::Hasher::new();
    for (name, shape, bytes) in all {
        h.update(name.as_bytes());
        h.update(&[0]);
        for d in shape {
            h.update(&(*d as u64).to_le_bytes());
        }
        h.update(bytes);
    }
    h.finalize()
}

fn bytes_of(d: &TensorData) -> Vec<u8> {
    match d {
        TensorData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        TensorData::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

impl AgentMeta {
    fn to_map(&self, crc: u32) -> Result<HashMap<String, String>, String> {
        let mut m = HashMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("format", "pt".into());
        put("maces_layout", LAYOUT_VERSION.into());
        put("maces_version", self.maces_version.clone());
        put("family", self.variant.agent.settings().family().into());
        put(
            "algorithm",
            self.variant
                .agent
                .settings()
                .algorithm()
                .unwrap_or_else(|| "dqn".into()),
        );
        put("experiment", self.experiment.clone());
        put("experiment_seed", self.experiment_seed.to_string());
        put("variant", json(&self.variant)?);
        put("agent_config", json(&self.variant.agent)?);
        put("env_config", json(&self.variant.env)?);
        put("trial", self.trial.to_string());
        put("agent", self.agent.to_string());
        put("tag", self.tag.clone());
        put("episodes", self.episodes.to_string());
        put("steps", self.steps.to_string());
        put("updates", self.updates.to_string());
        put("seeds", json(&self.seeds)?);
        put("observation_space", self.observation_space.clone());
        put("action_space", self.action_space.clone());
        if let Some(w) = self.window_mean {
            put("window_mean", format!("{w:?}"));
        }
        put("data_crc32", format!("{crc:08x}"));
        Ok(m)
    }

    fn from_map(m: &HashMap<String, String>) -> Result<(AgentMeta, u32), String> {
        let get = |k: &str| {
            m.get(k)
                .ok_or_else(|| format!("its header has no `{k}` entry"))
        };
        let num = |k: &str| -> Result<u64, String> {
            get(k)?
                .parse::<u64>()
                .map_err(|_| format!("header entry `{k}` is not a whole number"))
        };
        let variant: Variant = serde_json::from_str(get("variant")?)
            .map_err(|e| format!("header entry `variant` does not parse: {e}"))?;
        let seeds: AgentSeeds = serde_json::from_str(get("seeds")?)
            .map_err(|e| format!("header entry `seeds` does not parse: {e}"))?;
        let window_mean = match m.get("window_mean") {
            None => None,
            Some(w) => Some(
                w.parse::<f64>()
                    .map_err(|_| "header entry `window_mean` is not a number".to_string())?,
            ),
        };
        let crc = u32::from_str_radix(get("data_crc32")?, 16)
            .map_err(|_| "header entry `data_crc32` is not a checksum".to_string())?;
        Ok((
            AgentMeta {
                maces_version: get("maces_version")?.clone(),
                experiment: get("experiment")?.clone(),
                experiment_seed: num("experiment_seed")?,
                variant,
                trial: num("trial")? as usize,
                agent: num("agent")? as usize,
                tag: get("tag")?.clone(),
                episodes: num("episodes")? as usize,
                steps: num("steps")?,
                updates: num("updates")?,
                seeds,
                observation_space: get("observation_space")?.clone(),
                action_space: get("action_space")?.clone(),
                window_mean,
            },
            crc,
        ))
    }
}

/// JSON text of a header entry.
fn json<T: serde::Serialize>(v: &T) -> Result<String, String> {
    serde_json::to_string(v).map_err(|e| e.to_string())
}

impl AgentFile {
    /// The file's bytes: safetensors with the metadata in its header.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let raw: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = self
            .tensors
            .0
            .iter()
            .map(|t| {
                let dtype = match t.data {
                    TensorData::F32(_) => Dtype::F32,
                    TensorData::F64(_) => Dtype::F64,
                };
                (t.name.clone(), dtype, t.shape.clone(), bytes_of(&t.data))
            })
            .collect();
        let crc = checksum(
            raw.iter()
                .map(|(n, _, s, b)| (n.as_str(), s.as_slice(), b.as_slice())),
        );
        let views = raw
            .iter()
            .map(|(n, d, s, b)| {
                TensorView::new(*d, s.clone(), b)
                    .map(|v| (n.clone(), v))
                    .map_err(|e| format!("tensor `{n}`: {e}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let meta = self.meta.to_map(crc)?;
        safetensors::serialize(views, Some(meta)).map_err(|e| e.to_string())
    }

    /// Reads an agent back from the bytes of `path` (named in errors).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<AgentFile, AgentFileError> {
        let err = |what: String| AgentFileError {
            path: path.to_path_buf(),
            what,
        };
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| err(format!("not a safetensors file, or a truncated one ({e})")))?;
        let m = header.metadata().as_ref().ok_or_else(|| {
            err("a safetensors file without metadata: not a maces agent file".into())
        })?;
        match m.get("maces_layout") {
            None => {
                return Err(err(
                    "a safetensors file, but not a maces agent file (no `maces_layout` entry)"
                        .into(),
                ));
            }
            Some(v) if v != LAYOUT_VERSION => {
                return Err(err(format!(
                    "agent file layout version {v}; this maces ({}) reads version {LAYOUT_VERSION}",
                    env!("CARGO_PKG_VERSION")
                )));
            }
            Some(_) => {}
        }
        let (meta, crc) = AgentMeta::from_map(m).map_err(err)?;
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| err(format!("truncated or damaged ({e})")))?;
        let views = st.tensors();
        let got = checksum(views.iter().map(|(n, v)| (n.as_str(), v.shape(), v.data())));
        if got != crc {
            return Err(err(format!(
                "damaged: the tensors' checksum is {got:08x}, the header says {crc:08x}"
            )));
        }
        let mut tensors = Vec::with_capacity(views.len());
        for (name, v) in views {
            let data = match v.dtype() {
                Dtype::F32 => TensorData::F32(
                    v.data()
                        .chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                ),
                Dtype::F64 => TensorData::F64(
                    v.data()
                        .chunks_exact(8)
                        .map(|c| {
                            f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
                        })
                        .collect(),
                ),
                other => {
                    return Err(err(format!(
                        "tensor `{name}` is {other:?}; maces agents hold F32 and F64 tensors"
                    )));
                }
            };
            tensors.push(Tensor {
                name,
                shape: v.shape().to_vec(),
                data,
            });
        }
        // The learner's order (safetensors stores by dtype and name).
        Ok(AgentFile {
            meta,
            tensors: Tensors(tensors),
        })
    }

    /// Writes the file atomically (a `.tmp` beside it, renamed into place), creating its folder.
    pub fn write(&self, path: &Path) -> Result<(), AgentFileError> {
        let err = |p: &Path, what: String| AgentFileError {
            path: p.to_path_buf(),
            what,
        };
        let bytes = self.to_bytes().map_err(|w| err(path, w))?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
        }
        super::results::replace_file(path, &bytes).map_err(|(p, e)| err(&p, e.to_string()))
    }

    /// Reads an agent file; refuses anything that is not a regular file of at most
    /// [`MAX_FILE_BYTES`] before reading it.
    pub fn read(path: &Path) -> Result<AgentFile, AgentFileError> {
        let err = |what: String| AgentFileError {
            path: path.to_path_buf(),
            what,
        };
        let md = std::fs::metadata(path).map_err(|e| err(format!("cannot read it ({e})")))?;
        if !md.is_file() {
            return Err(err("not a regular file".into()));
        }
        if md.len() > MAX_FILE_BYTES {
            return Err(err(format!(
                "{} bytes: larger than any maces agent file ({MAX_FILE_BYTES} at most)",
                md.len()
            )));
        }
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read it ({e})")))?;
        Self::from_bytes(&bytes, path)
    }
}
