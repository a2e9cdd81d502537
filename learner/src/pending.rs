//! The episode a train-local checkpoint holds acted but not yet trained on.

use actor::acting::EpisodeSummary;

/// What a train-local checkpoint keeps of its runtime (`resume.json`'s `runtime`): with
/// `train.overlap_acting`, the episode acted but not trained on yet (its transitions are
/// in the checkpoint's replay), so the resumed run trains on it next as the stopped one
/// would have.
#[derive(Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Pending {
    pub(crate) episode: Option<EpisodeSummary>,
}

impl Pending {
    pub(crate) fn value(episode: &Option<EpisodeSummary>) -> anyhow::Result<serde_json::Value> {
        Ok(match episode {
            None => serde_json::Value::Null,
            Some(_) => serde_json::to_value(Pending {
                episode: episode.clone(),
            })?,
        })
    }

    /// Whether `runtime` is a train-local one holding an episode not yet trained on,
    /// which only `train-local --resume` goes on with.
    pub(crate) fn held_in(runtime: &serde_json::Value) -> bool {
        Self::read(runtime).is_ok_and(|p| p.episode.is_some())
    }

    pub(crate) fn read(value: &serde_json::Value) -> anyhow::Result<Self> {
        Ok(match value {
            serde_json::Value::Null => Self::default(),
            v => serde_json::from_value(v.clone())?,
        })
    }
}
