//! Fixed-length config arrays checked both ways: serde's own `[T; N]` stops reading after N items
//! and ignores the rest, so a longer array would be silently cut short.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer};

/// Deserialises exactly `N` items; fewer or more is an error naming both counts.
pub fn deserialize<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let items: Vec<T> = Vec::deserialize(d)?;
    let len = items.len();
    items.try_into().map_err(|_| {
        D::Error::custom(format!(
            "expected an array of exactly {N} values, found {len}"
        ))
    })
}

/// [`deserialize`] for an optional array (with `#[serde(default)]`: absent is None).
pub fn deserialize_option<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    deserialize(d).map(Some)
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    struct Holder {
        #[serde(deserialize_with = "super::deserialize")]
        a: [f64; 3],
    }

    #[test]
    fn exact_length_only() {
        assert_eq!(
            toml::from_str::<Holder>("a = [1.0, 2.0, 3.0]").unwrap().a,
            [1.0, 2.0, 3.0]
        );
        for text in ["a = [1.0, 2.0]", "a = [1.0, 2.0, 3.0, 4.0]", "a = []"] {
            let err = toml::from_str::<Holder>(text).unwrap_err().to_string();
            assert!(err.contains("exactly 3"), "{text}: {err}");
        }
    }
}
