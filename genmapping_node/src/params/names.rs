//! ROS 2 names: validation, expansion (`~`, relative names) and remapping, as rcl does them.
//!
//! ros2-client takes names as given, so the node resolves every topic name here first: expand it
//! against the node's namespace and name, then apply the first remap rule whose (expanded) `from`
//! equals it. Substitutions (`{node}`, `{ns}`) are not supported; the node's own `{camera}`
//! pattern is substituted before a name gets here.

use std::fmt;

use thiserror::Error;

/// What is wrong with a name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NameProblem {
    /// The name is empty.
    Empty,
    /// The name ends in `/` (only the root namespace `/` may).
    TrailingSlash,
    /// Two slashes in a row.
    DoubleSlash,
    /// A character outside `[A-Za-z0-9_/~]`.
    BadChar(char),
    /// A token starts with a digit.
    LeadingDigit(String),
    /// `~` anywhere but alone or as the first token (`~/…`).
    MisplacedTilde,
    /// A fully qualified name or namespace that does not start with `/`.
    NotAbsolute,
    /// A node name that contains `/` or `~`.
    NotABaseName,
    /// Longer than ROS allows.
    TooLong(usize),
}

impl fmt::Display for NameProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NameProblem::Empty => f.write_str("it is empty"),
            NameProblem::TrailingSlash => f.write_str("it ends with '/'"),
            NameProblem::DoubleSlash => f.write_str("it contains '//'"),
            NameProblem::BadChar(c) => {
                write!(f, "character {c:?} is not allowed (only A-Z a-z 0-9 _ / ~)")
            }
            NameProblem::LeadingDigit(t) => write!(f, "token `{t}` starts with a digit"),
            NameProblem::MisplacedTilde => {
                f.write_str("'~' may only start the name, as `~` or `~/…`")
            }
            NameProblem::NotAbsolute => f.write_str("it must start with '/'"),
            NameProblem::NotABaseName => {
                f.write_str("a node name is one token: letters, digits and '_', no '/' or '~'")
            }
            NameProblem::TooLong(n) => write!(f, "it is {n} characters long (at most 255)"),
        }
    }
}

/// A name that ROS 2 would reject, with the reason.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid {what} `{name}`: {problem}")]
pub struct NameError {
    /// The name as given.
    pub name: String,
    /// What kind of name it was meant to be (`topic name`, `node name`, `namespace`).
    pub what: &'static str,
    /// Why it is invalid.
    pub problem: NameProblem,
}

fn fail(what: &'static str, name: &str, problem: NameProblem) -> NameError {
    NameError {
        name: name.to_string(),
        what,
        problem,
    }
}

/// Checks one `/`-separated token (not `~`).
fn check_token(what: &'static str, name: &str, token: &str) -> Result<(), NameError> {
    if let Some(c) = token
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        let problem = if c == '~' {
            NameProblem::MisplacedTilde
        } else {
            NameProblem::BadChar(c)
        };
        return Err(fail(what, name, problem));
    }
    if token.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(fail(
            what,
            name,
            NameProblem::LeadingDigit(token.to_string()),
        ));
    }
    Ok(())
}

/// Checks the tokens of a name whose leading `/` or `~` has been handled.
fn check_tokens(what: &'static str, name: &str, rest: &str) -> Result<(), NameError> {
    if rest.contains("//") {
        return Err(fail(what, name, NameProblem::DoubleSlash));
    }
    if rest.ends_with('/') {
        return Err(fail(what, name, NameProblem::TrailingSlash));
    }
    rest.split('/')
        .try_for_each(|token| check_token(what, name, token))
}

fn check_len(what: &'static str, name: &str) -> Result<(), NameError> {
    if name.len() > 255 {
        return Err(fail(what, name, NameProblem::TooLong(name.len())));
    }
    Ok(())
}

/// Validates a topic or service name as a user may write it: absolute (`/gps/fix`), relative
/// (`gps/fix`) or private (`~`, `~/map/divider`).
pub fn validate_topic_name(name: &str) -> Result<(), NameError> {
    const WHAT: &str = "topic name";
    if name.is_empty() {
        return Err(fail(WHAT, name, NameProblem::Empty));
    }
    check_len(WHAT, name)?;
    if name == "~" {
        return Ok(());
    }
    if let Some(rest) = name.strip_prefix("~/") {
        return check_tokens(WHAT, name, rest);
    }
    if name.starts_with('~') {
        return Err(fail(WHAT, name, NameProblem::MisplacedTilde));
    }
    if name == "/" {
        return Err(fail(WHAT, name, NameProblem::TrailingSlash));
    }
    check_tokens(WHAT, name, name.strip_prefix('/').unwrap_or(name))
}

/// Validates a fully qualified topic name (absolute, no `~`), as DDS will see it.
pub fn validate_full_name(name: &str) -> Result<(), NameError> {
    const WHAT: &str = "fully qualified name";
    if name.is_empty() {
        return Err(fail(WHAT, name, NameProblem::Empty));
    }
    check_len(WHAT, name)?;
    let Some(rest) = name.strip_prefix('/') else {
        return Err(fail(WHAT, name, NameProblem::NotAbsolute));
    };
    if rest.is_empty() {
        return Err(fail(WHAT, name, NameProblem::TrailingSlash));
    }
    check_tokens(WHAT, name, rest)
}

/// Validates a node's base name (`genmapping_node`: one token, no namespace).
pub fn validate_node_name(name: &str) -> Result<(), NameError> {
    const WHAT: &str = "node name";
    if name.is_empty() {
        return Err(fail(WHAT, name, NameProblem::Empty));
    }
    check_len(WHAT, name)?;
    if name.contains(['/', '~']) {
        return Err(fail(WHAT, name, NameProblem::NotABaseName));
    }
    check_token(WHAT, name, name)
}

/// Validates a namespace: `/` or an absolute name without a trailing slash (`/car1`).
pub fn validate_namespace(ns: &str) -> Result<(), NameError> {
    const WHAT: &str = "namespace";
    if ns.is_empty() {
        return Err(fail(WHAT, ns, NameProblem::Empty));
    }
    check_len(WHAT, ns)?;
    let Some(rest) = ns.strip_prefix('/') else {
        return Err(fail(WHAT, ns, NameProblem::NotAbsolute));
    };
    if rest.is_empty() {
        return Ok(());
    }
    check_tokens(WHAT, ns, rest)
}

/// A node's name and namespace, after `__node` / `__ns` remapping.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeIdentity {
    /// Base name, e.g. `genmapping_node`.
    pub name: String,
    /// Absolute namespace, `/` for the root.
    pub namespace: String,
}

impl NodeIdentity {
    /// A validated identity.
    pub fn new(name: &str, namespace: &str) -> Result<Self, NameError> {
        validate_node_name(name)?;
        validate_namespace(namespace)?;
        Ok(Self {
            name: name.to_string(),
            namespace: namespace.to_string(),
        })
    }

    /// The fully qualified node name, `/ns/name` (`/name` in the root namespace).
    pub fn fqn(&self) -> String {
        join(&self.namespace, &self.name)
    }
}

/// `ns` + `/` + `rest`, without doubling the slash of the root namespace.
fn join(ns: &str, rest: &str) -> String {
    if ns == "/" {
        format!("/{rest}")
    } else {
        format!("{ns}/{rest}")
    }
}

/// Expands a name to its fully qualified form for `node`: `~` → `/<ns>/<node>`, relative names
/// go under the namespace, absolute names stay as they are.
pub fn expand_name(name: &str, node: &NodeIdentity) -> Result<String, NameError> {
    validate_topic_name(name)?;
    let full = if name == "~" {
        node.fqn()
    } else if let Some(rest) = name.strip_prefix("~/") {
        format!("{}/{rest}", node.fqn())
    } else if name.starts_with('/') {
        name.to_string()
    } else {
        join(&node.namespace, name)
    };
    validate_full_name(&full)?;
    Ok(full)
}

/// Resolves the names a node uses: expansion, then the first matching remap rule, as in rcl.
#[derive(Debug, Clone, PartialEq)]
pub struct NameResolver {
    node: NodeIdentity,
    /// Expanded `(from, to)` pairs in command-line order.
    rules: Vec<(String, String)>,
}

impl NameResolver {
    /// A resolver for `node` with `rules` (`from`, `to`), which may be relative or private: both
    /// sides are expanded against `node` first, as rcl does.
    pub fn new<'a>(
        node: NodeIdentity,
        rules: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Self, NameError> {
        let rules = rules
            .into_iter()
            .map(|(from, to)| Ok((expand_name(from, &node)?, expand_name(to, &node)?)))
            .collect::<Result<Vec<_>, NameError>>()?;
        Ok(Self { node, rules })
    }

    /// The node whose names this resolves.
    pub fn node(&self) -> &NodeIdentity {
        &self.node
    }

    /// The fully qualified name `name` ends up as on the wire (before the DDS `rt` prefix).
    pub fn resolve(&self, name: &str) -> Result<String, NameError> {
        let full = expand_name(name, &self.node)?;
        // rcl applies the first rule that matches, not the last.
        Ok(self
            .rules
            .iter()
            .find(|(from, _)| *from == full)
            .map_or(full, |(_, to)| to.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car1() -> NodeIdentity {
        NodeIdentity::new("genmapping_node", "/car1").unwrap()
    }

    #[test]
    fn expansion_follows_rcl() {
        let n = car1();
        assert_eq!(
            expand_name("~/map/divider", &n).unwrap(),
            "/car1/genmapping_node/map/divider"
        );
        assert_eq!(expand_name("~", &n).unwrap(), "/car1/genmapping_node");
        assert_eq!(expand_name("gps/fix", &n).unwrap(), "/car1/gps/fix");
        assert_eq!(expand_name("/tf", &n).unwrap(), "/tf");
        let root = NodeIdentity::new("genmapping_node", "/").unwrap();
        assert_eq!(expand_name("gps/fix", &root).unwrap(), "/gps/fix");
        assert_eq!(
            expand_name("~/map/divider", &root).unwrap(),
            "/genmapping_node/map/divider"
        );
        assert_eq!(root.fqn(), "/genmapping_node");
        assert_eq!(car1().fqn(), "/car1/genmapping_node");
    }

    #[test]
    fn remaps_apply_to_fully_qualified_names() {
        let r = NameResolver::new(car1(), [("/gps/fix", "/ublox/fix")]).unwrap();
        assert_eq!(r.resolve("/gps/fix").unwrap(), "/ublox/fix");
        // `gps/fix` in /car1 is /car1/gps/fix, which that rule does not name.
        assert_eq!(r.resolve("gps/fix").unwrap(), "/car1/gps/fix");
        assert_eq!(r.resolve("/tf").unwrap(), "/tf");

        // Relative rules are expanded before matching, on both sides.
        let r = NameResolver::new(car1(), [("gps/fix", "ublox/fix"), ("~/map/x", "/x")]).unwrap();
        assert_eq!(r.resolve("gps/fix").unwrap(), "/car1/ublox/fix");
        assert_eq!(r.resolve("/car1/gps/fix").unwrap(), "/car1/ublox/fix");
        assert_eq!(r.resolve("~/map/x").unwrap(), "/x");

        // First matching rule wins, as in rcl.
        let r = NameResolver::new(car1(), [("/a", "/b"), ("/a", "/c")]).unwrap();
        assert_eq!(r.resolve("/a").unwrap(), "/b");
    }

    #[test]
    fn invalid_names_are_rejected_with_a_reason() {
        let cases = [
            ("", NameProblem::Empty),
            ("/gps//fix", NameProblem::DoubleSlash),
            ("/gps/fix/", NameProblem::TrailingSlash),
            ("/", NameProblem::TrailingSlash),
            ("/9cam/image", NameProblem::LeadingDigit("9cam".into())),
            ("2d", NameProblem::LeadingDigit("2d".into())),
            ("/cam front/image", NameProblem::BadChar(' ')),
            ("/cam-front", NameProblem::BadChar('-')),
            ("/{camera}/image_raw", NameProblem::BadChar('{')),
            ("/a/~/b", NameProblem::MisplacedTilde),
            ("~x", NameProblem::MisplacedTilde),
        ];
        for (name, problem) in cases {
            let e = validate_topic_name(name).unwrap_err();
            assert_eq!(e.problem, problem, "{name}");
            assert_eq!(e.name, name);
        }
        assert!(validate_topic_name("~/map/divider").is_ok());
        assert!(validate_topic_name("cam_front/image_raw").is_ok());
        assert!(validate_topic_name(&format!("/{}", "a".repeat(300))).is_err());

        assert_eq!(
            validate_full_name("gps/fix").unwrap_err().problem,
            NameProblem::NotAbsolute
        );
        assert_eq!(
            validate_node_name("ns/node").unwrap_err().problem,
            NameProblem::NotABaseName
        );
        assert_eq!(
            validate_node_name("1node").unwrap_err().problem,
            NameProblem::LeadingDigit("1node".into())
        );
        assert!(validate_node_name("mapper").is_ok());
        assert!(validate_namespace("/").is_ok());
        assert!(validate_namespace("/car1/left").is_ok());
        assert_eq!(
            validate_namespace("car1").unwrap_err().problem,
            NameProblem::NotAbsolute
        );
        assert_eq!(
            validate_namespace("/car1/").unwrap_err().problem,
            NameProblem::TrailingSlash
        );
        let e = NameResolver::new(car1(), [("/a", "b//c")]).unwrap_err();
        assert_eq!(e.problem, NameProblem::DoubleSlash);
    }
}
