//! The processes' log: `tracing` to stderr, filtered by the environment variable
//! [`LOG_FILTER_ENV`] (`tracing_subscriber`'s `EnvFilter` syntax, e.g. `debug` or
//! `delta_controller=debug,info`).

/// The environment variable that filters every delta-rt process's log.
pub const LOG_FILTER_ENV: &str = "DELTA_LOG";

/// Logs to stderr, filtered by [`LOG_FILTER_ENV`], else by `default_filter`. A second call (a
/// subscriber is already set) changes nothing.
pub fn init_stderr(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env(LOG_FILTER_ENV)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    // A stderr that cannot be written (a full disk under the file it goes to) costs the lines,
    // never the process: tracing-subscriber reports a failed write with `eprint!`, which panics.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .log_internal_errors(false)
        .try_init();
}

/// An error and its causes on one line, `error: cause: cause`, the way a process reports why it
/// failed. A cause whose text the line already ends with is left out: many errors (ours and
/// third parties') both write their source into their message and return it from `source()`,
/// and the plain chain (`anyhow`'s `{:#}`) would say it twice.
pub fn error_line(error: &(dyn std::error::Error + 'static)) -> String {
    let mut line = error.to_string();
    let mut cause = error.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !line.ends_with(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::error_line;

    #[derive(Debug)]
    struct Wrapper {
        message: String,
        source: std::io::Error,
    }

    impl std::fmt::Display for Wrapper {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(&self.message)
        }
    }

    impl std::error::Error for Wrapper {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    fn not_found() -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::NotFound, "no such file")
    }

    #[test]
    fn a_cause_the_message_already_states_is_said_once() {
        let e = Wrapper {
            message: "a.toml: cannot read: no such file".into(),
            source: not_found(),
        };
        assert_eq!(error_line(&e), "a.toml: cannot read: no such file");
    }

    #[test]
    fn a_cause_the_message_does_not_state_follows_it() {
        let e = Wrapper {
            message: "a.toml: cannot read".into(),
            source: not_found(),
        };
        assert_eq!(error_line(&e), "a.toml: cannot read: no such file");
    }
}
