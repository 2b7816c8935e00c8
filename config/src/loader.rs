//! The layers, merged and read strictly: a key that no field takes is an error, wherever it came
//! from, with the nearest known key.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{Error, Origin, Result, Validate};

/// How a program finds its configuration: defaults < file < environment < flags.
#[derive(Debug, Clone, Copy)]
pub struct Loader {
    /// Read when no file is given, if it exists (`tpose.toml`).
    pub default_file: &'static str,
    /// Every environment variable that starts with this is a key: after it, `__` separates
    /// tables and the name is lowercased (`TPOSE_LIMITS__MAX_SAMPLES` is `limits.max_samples`).
    pub env_prefix: &'static str,
    /// Variables under the prefix that belong to other programs: exact names, or prefixes
    /// ending in `*` (`TPOSE_ROS2__*`). Any other variable under the prefix must be a key.
    pub env_others: &'static [&'static str],
}

impl Loader {
    /// Loads and validates from the process's environment.
    pub fn load<T>(&self, file: Option<&Path>, flags: &[(String, String)]) -> Result<T>
    where
        T: DeserializeOwned + Serialize + Default + Validate,
    {
        self.load_from(file, std::env::vars(), flags)
    }

    /// Loads and validates with `env` standing for the environment (tests pass their own).
    /// `flags` are `key=value` pairs with dotted keys (`limits.max_samples`, `models[0].name`).
    pub fn load_from<T>(
        &self,
        file: Option<&Path>,
        env: impl IntoIterator<Item = (String, String)>,
        flags: &[(String, String)],
    ) -> Result<T>
    where
        T: DeserializeOwned + Serialize + Default + Validate,
    {
        let parse = |e: config::ConfigError| Error::Parse(e.to_string());
        let mut b = config::Config::builder();
        let file_path = match file {
            Some(f) if !f.exists() => return Err(Error::MissingFile(f.to_path_buf())),
            Some(f) => {
                b = b.add_source(config::File::from(f).format(config::FileFormat::Toml));
                f.to_path_buf()
            }
            None => {
                b = b.add_source(
                    config::File::with_name(self.default_file)
                        .format(config::FileFormat::Toml)
                        .required(false),
                );
                PathBuf::from(self.default_file)
            }
        };
        // (variable, key) of every variable under the prefix that is not another program's.
        let vars: Vec<(String, String, String)> = env
            .into_iter()
            .filter(|(k, _)| k.starts_with(self.env_prefix) && !self.belongs_elsewhere(k))
            .map(|(k, v)| {
                let key = k[self.env_prefix.len()..].to_lowercase().replace("__", ".");
                (k, key, v)
            })
            .collect();
        for (var, key, _) in &vars {
            if key.is_empty() || key.split('.').any(str::is_empty) {
                return Err(Error::UnknownKey {
                    key: key.clone(),
                    origin: Origin::Env(var.clone()),
                    nearest: None,
                });
            }
        }
        // Environment above the file, flags above both: `config` applies overrides in order.
        for (_, key, v) in &vars {
            b = b.set_override(key.as_str(), v.as_str()).map_err(parse)?;
        }
        for (k, v) in flags {
            b = b.set_override(k.as_str(), v.as_str()).map_err(parse)?;
        }
        let merged = b.build().map_err(parse)?;
        let mut ignored = Vec::new();
        let value: T = serde_ignored::deserialize(merged, |p| ignored.push(p.to_string()))
            .map_err(|e: config::ConfigError| Error::Parse(e.to_string()))?;
        if let Some(key) = ignored.into_iter().next() {
            let origin = if flags.iter().any(|(k, _)| related(&normal(k), &key)) {
                Origin::Flag
            } else if let Some((var, _, _)) = vars.iter().find(|(_, k, _)| related(k, &key)) {
                Origin::Env(var.clone())
            } else {
                Origin::File(file_path)
            };
            let known = known_keys(&T::default());
            return Err(Error::UnknownKey {
                nearest: nearest(&key, &known),
                key,
                origin,
            });
        }
        value.validate()?;
        Ok(value)
    }

    fn belongs_elsewhere(&self, var: &str) -> bool {
        self.env_others.iter().any(|o| match o.strip_suffix('*') {
            Some(prefix) => var.starts_with(prefix),
            None => var == *o,
        })
    }
}

/// A flag's key as the merged tree names it: `models[0].name` is `models.0.name`.
fn normal(key: &str) -> String {
    key.replace('[', ".").replace(']', "").to_lowercase()
}

/// One key is the other or a table above it.
fn related(a: &str, b: &str) -> bool {
    let under =
        |x: &str, y: &str| x.len() > y.len() && x.starts_with(y) && x[y.len()..].starts_with('.');
    a == b || under(a, b) || under(b, a)
}

/// Every key the defaults have, tables included, dotted (`limits`, `limits.max_samples`).
pub fn known_keys<T: Serialize>(defaults: &T) -> Vec<String> {
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut Vec<String>) {
        if let serde_json::Value::Object(m) = v {
            for (k, child) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(&key, child, out);
                out.push(key);
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(v) = serde_json::to_value(defaults) {
        walk("", &v, &mut out);
    }
    out
}

/// The known key nearest to `key` in edit distance, if it is near enough to be a misspelling.
fn nearest(key: &str, known: &[String]) -> Option<String> {
    // Compare like with like: the key with the known keys as deep as it is.
    let depth = key.split('.').count();
    known
        .iter()
        .filter(|k| k.split('.').count() == depth)
        .map(|k| (strsim::damerau_levenshtein(key, k), k))
        .filter(|(d, _)| *d <= (key.len() / 3).max(2))
        .min_by_key(|(d, _)| *d)
        .map(|(_, k)| k.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize, serde::Serialize)]
    #[serde(default)]
    struct Inner {
        max_samples: u32,
    }

    #[derive(Debug, Default, serde::Deserialize, serde::Serialize)]
    #[serde(default)]
    struct Conf {
        listen: String,
        session_idle_s: f64,
        limits: Inner,
    }

    impl Validate for Conf {
        fn validate(&self) -> Result<()> {
            crate::check::count("limits.max_samples", self.limits.max_samples.into(), 0, 100)
        }
    }

    const L: Loader = Loader {
        default_file: "no-such-file-here.toml",
        env_prefix: "TPOSE_",
        env_others: &["TPOSE_DATA", "TPOSE_ROS2__*"],
    };

    fn env(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    fn flags(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        env(pairs)
    }

    #[test]
    fn layers_in_order_and_strings_coerce() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("t.toml");
        std::fs::write(&f, "listen = \"file\"\n[limits]\nmax_samples = 1\n").unwrap();
        let c: Conf = L.load_from(Some(&f), env(&[]), &[]).unwrap();
        assert_eq!((c.listen.as_str(), c.limits.max_samples), ("file", 1));
        let e = env(&[("TPOSE_LISTEN", "env"), ("TPOSE_LIMITS__MAX_SAMPLES", "2")]);
        let c: Conf = L.load_from(Some(&f), e.clone(), &[]).unwrap();
        assert_eq!((c.listen.as_str(), c.limits.max_samples), ("env", 2));
        let c: Conf = L
            .load_from(Some(&f), e, &flags(&[("limits.max_samples", "3")]))
            .unwrap();
        assert_eq!((c.listen.as_str(), c.limits.max_samples), ("env", 3));
        // Others' variables are not keys; a value out of range names its key.
        let c: Result<Conf> = L.load_from(
            None,
            env(&[("TPOSE_DATA", "x"), ("TPOSE_ROS2__SERVER", "y")]),
            &[],
        );
        assert!(c.is_ok());
        let c: Result<Conf> = L.load_from(None, env(&[]), &flags(&[("limits.max_samples", "101")]));
        assert_eq!(c.unwrap_err().key(), Some("limits.max_samples"));
    }

    #[test]
    fn unknown_keys_are_named_with_their_origin_and_nearest_key() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("t.toml");
        std::fs::write(&f, "[limts]\nmax_samples = 1\n").unwrap();
        let e = L.load_from::<Conf>(Some(&f), env(&[]), &[]).unwrap_err();
        let Error::UnknownKey {
            key,
            origin,
            nearest,
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!(
            (key.as_str(), nearest.as_deref()),
            ("limts", Some("limits"))
        );
        assert_eq!(origin, &Origin::File(f.clone()));
        std::fs::write(&f, "sesion_idle_s = 1\n").unwrap();
        let e = L
            .load_from::<Conf>(Some(&f), env(&[]), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`sesion_idle_s`") && e.contains("`session_idle_s`"),
            "{e}"
        );

        let e = L
            .load_from::<Conf>(None, env(&[("TPOSE_LIMTS__MAX_SAMPLES", "3")]), &[])
            .unwrap_err();
        let Error::UnknownKey {
            origin, nearest, ..
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!(origin, &Origin::Env("TPOSE_LIMTS__MAX_SAMPLES".into()));
        assert_eq!(nearest.as_deref(), Some("limits"));
        let e = L
            .load_from::<Conf>(None, env(&[]), &flags(&[("limits.max_sampels", "3")]))
            .unwrap_err();
        let Error::UnknownKey {
            key,
            origin,
            nearest,
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!(origin, &Origin::Flag);
        assert_eq!(
            (key.as_str(), nearest.as_deref()),
            ("limits.max_sampels", Some("limits.max_samples"))
        );
        // Nothing near: no guess.
        let e = L
            .load_from::<Conf>(None, env(&[("TPOSE_ZZZZZZZZ", "1")]), &[])
            .unwrap_err();
        assert!(matches!(e, Error::UnknownKey { nearest: None, .. }), "{e}");
        let e = L
            .load_from::<Conf>(None, env(&[("TPOSE_", "1")]), &[])
            .unwrap_err();
        assert!(matches!(e, Error::UnknownKey { .. }), "{e}");
    }

    #[test]
    fn wrong_types_name_the_key() {
        let e = L
            .load_from::<Conf>(None, env(&[]), &flags(&[("limits.max_samples", "many")]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_samples"), "{e}");
    }
}
