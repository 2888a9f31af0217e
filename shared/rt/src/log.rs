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
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
