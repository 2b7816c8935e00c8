//! ROS 2 topic names: checked as ROS 2 checks them, split for `ros2_client::Name`, and mangled as
//! DDS sees them (`/a/b` → `rt/a/b`).

/// `(namespace, base name)` of an absolute topic name like `/spencer/perception/tracked_persons`.
pub fn topic(name: &str) -> Result<(String, String), String> {
    let Some(rest) = name.strip_prefix('/') else {
        return Err(format!("topic `{name}` must be absolute (start with /)"));
    };
    let tokens: Vec<&str> = rest.split('/').collect();
    let ok = |t: &str| {
        let mut c = t.chars();
        c.next()
            .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
            && c.all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !t.contains("__")
    };
    if tokens.iter().any(|t| !ok(t)) {
        return Err(format!(
            "topic `{name}`: each part a letter or _ then letters, digits, single _"
        ));
    }
    let (base, ns) = tokens
        .split_last()
        .ok_or_else(|| format!("topic `{name}` is empty"))?;
    Ok((format!("/{}", ns.join("/")), (*base).to_string()))
}

/// The DDS topic of a ROS 2 topic.
pub fn dds_topic(name: &str) -> String {
    format!("rt{name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_split_and_bad_ones_say_why() {
        assert_eq!(
            topic("/spencer/perception/tracked_persons"),
            Ok(("/spencer/perception".into(), "tracked_persons".into()))
        );
        assert_eq!(topic("/people"), Ok(("/".into(), "people".into())));
        assert!(topic("people").is_err_and(|e| e.contains("absolute")));
        for bad in ["/a//b", "/a/", "/1a", "/a b", "/a__b"] {
            assert!(topic(bad).is_err(), "{bad}");
        }
        assert_eq!(dds_topic("/tpose/markers"), "rt/tpose/markers");
    }
}
