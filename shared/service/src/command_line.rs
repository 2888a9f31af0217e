//! Parsed arguments turned back into a command line, so that whoever starts a process builds its
//! command line from the process's own argument type: a flag is named once, beside its field.

use crate::CommonArgs;
use delta_protocol::Role;
use std::ffi::OsString;

/// A command line built flag by flag, each value as the process's parser reads it back.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct CommandLine(Vec<OsString>);

impl CommandLine {
    pub fn new() -> Self {
        Self::default()
    }

    /// A bare word: a subcommand.
    pub fn word(&mut self, word: impl Into<OsString>) -> &mut Self {
        self.0.push(word.into());
        self
    }

    /// `flag value`.
    pub fn value(&mut self, flag: &str, value: impl Into<OsString>) -> &mut Self {
        self.0.push(flag.into());
        self.0.push(value.into());
        self
    }

    /// `flag value` when there is a value.
    pub fn option(&mut self, flag: &str, value: Option<impl Into<OsString>>) -> &mut Self {
        if let Some(v) = value {
            self.value(flag, v);
        }
        self
    }

    /// `flag value` once for every value (a repeatable option).
    pub fn each<V: Into<OsString>>(
        &mut self,
        flag: &str,
        values: impl IntoIterator<Item = V>,
    ) -> &mut Self {
        for v in values {
            self.value(flag, v);
        }
        self
    }

    /// `flag value` with the name clap gives the enum's value.
    pub fn choice<T: clap::ValueEnum>(&mut self, flag: &str, value: &T) -> &mut Self {
        let name = value
            .to_possible_value()
            .expect("every value of the project's argument enums has a name");
        self.value(flag, name.get_name())
    }

    /// [`CommandLine::choice`] when there is a value.
    pub fn option_choice<T: clap::ValueEnum>(
        &mut self,
        flag: &str,
        value: Option<&T>,
    ) -> &mut Self {
        if let Some(v) = value {
            self.choice(flag, v);
        }
        self
    }

    /// `flag` alone when `on`.
    pub fn flag(&mut self, flag: &str, on: bool) -> &mut Self {
        if on {
            self.0.push(flag.into());
        }
        self
    }

    pub fn into_args(self) -> Vec<OsString> {
        self.0
    }
}

/// The arguments of one service binary: which process it is, its [`CommonArgs`], and the
/// command line its parser turns back into the same arguments.
pub trait ServiceArgs {
    /// The process these arguments start, and its binary's name.
    const ROLE: Role;
    const BINARY: &'static str;

    fn common(&self) -> &CommonArgs;

    fn common_mut(&mut self) -> &mut CommonArgs;

    /// Writes the service's own options (the common ones are written before them).
    fn push_own(&self, line: &mut CommandLine);

    /// The command line, program name excluded: the common options first, then the service's
    /// own.
    fn to_args(&self) -> Vec<OsString> {
        let mut line = CommandLine::new();
        self.common().push_to(&mut line);
        self.push_own(&mut line);
        line.into_args()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug, PartialEq)]
    struct Probe {
        #[command(flatten)]
        common: CommonArgs,
    }

    #[test]
    fn the_common_options_parse_back_to_themselves() {
        let common = CommonArgs {
            config: Some("/etc/delta-rt/cell one.toml".into()),
            cell: Some("east".into()),
            ipc_root: Some("/run/delta-rt/".into()),
            ipc_prefix: Some("t1_".into()),
            summary: Some("runs/x/delta-controller.json".into()),
        };
        let mut line = CommandLine::new();
        common.push_to(&mut line);
        let mut argv = vec![OsString::from("probe")];
        argv.extend(line.into_args());
        assert_eq!(Probe::try_parse_from(argv).unwrap(), Probe { common });
    }

    #[test]
    fn absent_options_and_false_flags_are_left_out() {
        let mut line = CommandLine::new();
        line.option("--rate", None::<String>).flag("--pace", false);
        CommonArgs::default().push_to(&mut line);
        assert!(line.into_args().is_empty());
    }
}
