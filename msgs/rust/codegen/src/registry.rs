//! A set of parsed messages with their cross references resolved.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::fs;
use std::path::{Path, PathBuf};

use crate::error::CodegenError;
use crate::parse::{parse_msg, MsgSpec};

/// The rosbag2 delimiter line: exactly 80 `=`.
pub const DEFINITION_DELIMITER: &str =
    "================================================================================";

/// Messages keyed by `pkg/Type`.
#[derive(Debug, Default, Clone)]
pub struct Registry {
    specs: BTreeMap<String, MsgSpec>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CodegenError + '_ {
    move |source| CodegenError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one parsed message.
    ///
    /// # Errors
    /// [`CodegenError::Duplicate`] if the type is already there.
    pub fn add(&mut self, spec: MsgSpec) -> Result<(), CodegenError> {
        let key = format!("{}/{}", spec.package, spec.name);
        if self.specs.contains_key(&key) {
            return Err(CodegenError::Duplicate(key));
        }
        self.specs.insert(key, spec);
        Ok(())
    }

    /// Parses and adds every `*.msg` of `msg_dir` as messages of `package`; returns the
    /// files read, sorted.
    ///
    /// # Errors
    /// I/O errors, parse errors and duplicates.
    pub fn add_package_dir(
        &mut self,
        package: &str,
        msg_dir: &Path,
    ) -> Result<Vec<PathBuf>, CodegenError> {
        let mut files: Vec<PathBuf> = fs::read_dir(msg_dir)
            .map_err(io_err(msg_dir))?
            .map(|entry| entry.map(|e| e.path()).map_err(io_err(msg_dir)))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "msg"))
            .collect();
        files.sort();
        for path in &files {
            let text = fs::read_to_string(path).map_err(io_err(path))?;
            let name = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default();
            self.add(parse_msg(package, name, &text)?)?;
        }
        Ok(files)
    }

    /// Adds every `<root>/<package>/msg/*.msg`; returns the files read.
    ///
    /// # Errors
    /// As [`Registry::add_package_dir`].
    pub fn add_tree(&mut self, root: &Path) -> Result<Vec<PathBuf>, CodegenError> {
        let mut packages: Vec<PathBuf> = fs::read_dir(root)
            .map_err(io_err(root))?
            .map(|entry| entry.map(|e| e.path()).map_err(io_err(root)))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .filter(|p| p.join("msg").is_dir())
            .collect();
        packages.sort();
        let mut files = Vec::new();
        for dir in packages {
            let package = dir
                .file_name()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string();
            files.extend(self.add_package_dir(&package, &dir.join("msg"))?);
        }
        Ok(files)
    }

    /// The message `pkg/Type`.
    pub fn get(&self, name: &str) -> Option<&MsgSpec> {
        self.specs.get(name)
    }

    /// All messages, ordered by `pkg/Type`.
    pub fn specs(&self) -> impl Iterator<Item = &MsgSpec> {
        self.specs.values()
    }

    /// The packages present, sorted.
    pub fn packages(&self) -> BTreeSet<&str> {
        self.specs.values().map(|s| s.package.as_str()).collect()
    }

    /// Checks that every field type is known and that no type contains itself.
    ///
    /// # Errors
    /// [`CodegenError::UnknownType`] or [`CodegenError::Recursive`].
    pub fn validate(&self) -> Result<(), CodegenError> {
        for spec in self.specs.values() {
            for field in &spec.fields {
                if let Some(dep) = field.base.dependency_name() {
                    if !self.specs.contains_key(&dep) {
                        return Err(CodegenError::UnknownType {
                            user: spec.type_name(),
                            field: field.name.clone(),
                            missing: dep,
                        });
                    }
                }
            }
        }
        for key in self.specs.keys() {
            self.check_acyclic(key, &mut Vec::new())?;
        }
        Ok(())
    }

    fn check_acyclic(&self, key: &str, path: &mut Vec<String>) -> Result<(), CodegenError> {
        if path.iter().any(|p| p == key) {
            return Err(CodegenError::Recursive(key.to_string()));
        }
        path.push(key.to_string());
        if let Some(spec) = self.specs.get(key) {
            for dep in spec.dependencies() {
                self.check_acyclic(&dep, path)?;
            }
        }
        path.pop();
        Ok(())
    }

    /// The complete definition of `pkg/Type` in rosbag2's `ros2msg` encoding: the type's
    /// own `.msg` text, then for each dependency not yet written (sorted by name,
    /// depth first) a newline, a line of 80 `=`, a line `MSG: pkg/Type` and its text.
    /// This is what rosbag2's `LocalMessageDefinitionSource` stores.
    ///
    /// # Errors
    /// [`CodegenError::UnknownType`] for a missing type (run [`Registry::validate`] first
    /// to also exclude recursion).
    pub fn full_definition(&self, name: &str) -> Result<String, CodegenError> {
        let mut seen = HashSet::new();
        self.append_definition(name, &mut seen)
    }

    fn append_definition(
        &self,
        name: &str,
        seen: &mut HashSet<String>,
    ) -> Result<String, CodegenError> {
        let spec = self
            .specs
            .get(name)
            .ok_or_else(|| CodegenError::UnknownType {
                user: name.to_string(),
                field: String::new(),
                missing: name.to_string(),
            })?;
        let mut out = spec.text.clone();
        for dep in spec.dependencies() {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(DEFINITION_DELIMITER);
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                out.push_str(&self.append_definition(&dep, seen)?);
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn registry(files: &[(&str, &str, &str)]) -> Registry {
        let mut reg = Registry::new();
        for (pkg, name, text) in files {
            reg.add(parse_msg(pkg, name, text).unwrap()).unwrap();
        }
        reg
    }

    #[test]
    fn full_definition_matches_rosbag2_layout() {
        let reg = registry(&[
            ("p", "Outer", "p/Inner a\nq/Leaf[] leaves\nInner b\n"),
            ("p", "Inner", "q/Leaf leaf\n"),
            ("q", "Leaf", "int32 v\n"),
        ]);
        reg.validate().unwrap();
        let bar = "=".repeat(80);
        let want = format!(
            "p/Inner a\nq/Leaf[] leaves\nInner b\n\n{bar}\nMSG: p/Inner\nq/Leaf leaf\n\
             \n{bar}\nMSG: q/Leaf\nint32 v\n"
        );
        // q/Leaf is written once, under p/Inner where it is first reached.
        assert_eq!(reg.full_definition("p/Outer").unwrap(), want);
        assert_eq!(reg.full_definition("q/Leaf").unwrap(), "int32 v\n");
    }

    #[test]
    fn validate_reports_unknown_and_recursive_types() {
        let reg = registry(&[("p", "A", "p/Missing m\n")]);
        let e = reg.validate().unwrap_err();
        assert!(
            matches!(e, CodegenError::UnknownType { ref missing, .. } if missing == "p/Missing")
        );

        let reg = registry(&[("p", "A", "B[] b\n"), ("p", "B", "A a\n")]);
        assert!(matches!(
            reg.validate().unwrap_err(),
            CodegenError::Recursive(_)
        ));
    }

    #[test]
    fn duplicates_are_rejected() {
        let mut reg = registry(&[("p", "A", "int8 x\n")]);
        let e = reg
            .add(parse_msg("p", "A", "int8 y\n").unwrap())
            .unwrap_err();
        assert!(matches!(e, CodegenError::Duplicate(ref k) if k == "p/A"));
    }
}
