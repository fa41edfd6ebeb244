//! correspondence-node's settings: one TOML table, every key documented, a typo an error. The
//! types live in `stage-config` (the supervisor hands them over whole); the README documents them.

pub use stage_config::correspondence_settings::{
    Config, ConfigError, DualArmConfig, GripperConfig, SafetyConfig, ScalingConfig, WcfPose,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_readme_config_parses_and_equals_the_defaults() {
        let readme = include_str!("../README.md");
        let start = readme.find("```toml\n").expect("README has a TOML block") + 8;
        let end = start + readme[start..].find("```").unwrap();
        let parsed = Config::from_toml(&readme[start..end]).unwrap();
        assert_eq!(parsed, Config::default(), "the README documents the defaults");
    }

    #[test]
    fn numbers_that_cannot_work_are_refused_with_their_key() {
        Config::default().validate().unwrap();
        for (toml, key) in [
            ("stale_after_s = -1.0", "stale_after_s"),
            ("settle_s = 2.0", "settle_s"),
            ("[scaling]\nalpha_fine = nan", "scaling.alpha_fine"),
            (
                "[scaling]\nclutch_on_below = 0.9\nclutch_off_above = 0.5",
                "scaling.clutch_on_below",
            ),
            (
                "[safety]\nworkspace_min_m = [1.0, 0.0, 0.0]\nworkspace_max_m = [0.5, 1.0, 1.0]",
                "safety.workspace",
            ),
            ("[scaling]\nclutch_release_s = -0.1", "scaling.clutch_release_s"),
            ("[strokes]\nmin_samples = 0", "strokes.min_samples"),
            ("[wizard]\nstroke_s = 0.0", "wizard.stroke_s"),
        ] {
            let err = Config::from_toml(toml)
                .unwrap()
                .validate()
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{toml}: {err}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, ..Default::default() })]

        /// The settings reader takes any mutation of the documented settings: settings that
        /// validate, or a clear error; never a panic.
        #[test]
        fn any_mutation_of_the_readme_settings_is_read_or_refused(
            edits in proptest::collection::vec((0.0f64..1.0, proptest::prelude::any::<char>()), 1..6),
        ) {
            let readme = include_str!("../README.md");
            let start = readme.find("```toml\n").unwrap() + 8;
            let end = start + readme[start..].find("```").unwrap();
            let mut text: Vec<char> = readme[start..end].chars().collect();
            for (at, c) in &edits {
                let i = ((*at * text.len() as f64) as usize).min(text.len() - 1);
                text[i] = *c;
            }
            let text: String = text.into_iter().collect();
            let outcome = std::panic::catch_unwind(|| {
                Config::from_toml(&text).map_err(|e| e.to_string()).and_then(|c| c.validate().map_err(|e| e.to_string()))
            });
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(e)) => proptest::prop_assert!(!e.is_empty()),
                Err(_) => proptest::prop_assert!(false, "the settings reader panicked on {text:?}"),
            }
        }
    }

    #[test]
    fn a_typo_in_a_key_is_an_error() {
        let err = Config::from_toml("[scaling]\nalpha_corse = 0.5\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("alpha_corse"), "{err}");
    }
}
