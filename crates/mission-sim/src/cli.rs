//! The missions' small command-line reader: flags with or without one value, errors as
//! messages that end with the usage line (the binaries print them and exit with 2).

use std::fmt::Display;
use std::str::FromStr;

/// Walks `--flag [value]` arguments.
///
/// ```
/// let args: Vec<String> = ["--stones", "5", "--quick"].map(String::from).to_vec();
/// let mut cli = mission_sim::cli::Cli::new(&args, "usage: demo [--stones N] [--quick]");
/// let (mut stones, mut quick) = (0usize, false);
/// while let Some(flag) = cli.next_flag() {
///     match flag {
///         "--stones" => stones = cli.value()?,
///         "--quick" => quick = true,
///         other => return Err(cli.unknown(other)),
///     }
/// }
/// assert_eq!((stones, quick), (5, true));
/// # Ok::<(), String>(())
/// ```
pub struct Cli<'a> {
    args: &'a [String],
    next: usize,
    flag: &'a str,
    usage: &'a str,
}

impl<'a> Cli<'a> {
    /// Reads `args` (without the program name); `usage` ends every error message.
    pub fn new(args: &'a [String], usage: &'a str) -> Self {
        Self {
            args,
            next: 0,
            flag: "",
            usage,
        }
    }

    /// The next flag, or `None` at the end.
    pub fn next_flag(&mut self) -> Option<&'a str> {
        let flag = self.args.get(self.next)?;
        self.next += 1;
        self.flag = flag;
        Some(flag)
    }

    /// The raw value after the current flag.
    pub fn raw_value(&mut self) -> Result<&'a str, String> {
        let v = self
            .args
            .get(self.next)
            .ok_or_else(|| format!("{} needs a value\n{}", self.flag, self.usage))?;
        self.next += 1;
        Ok(v)
    }

    /// The value after the current flag, parsed; the error names the flag.
    pub fn value<T: FromStr>(&mut self) -> Result<T, String>
    where
        T::Err: Display,
    {
        let flag = self.flag;
        let raw = self.raw_value()?;
        raw.parse()
            .map_err(|e| format!("{flag} {raw:?}: {e}\n{}", self.usage))
    }

    /// The value after the current flag, one of the named `options`; the error names the
    /// flag and lists the options in their order.
    ///
    /// ```
    /// let args: Vec<String> = ["--mode", "fast", "--mode", "slow"].map(String::from).to_vec();
    /// let mut cli = mission_sim::cli::Cli::new(&args, "usage: demo [--mode fast|safe]");
    /// let modes = [("fast", 1), ("safe", 2)];
    /// cli.next_flag();
    /// assert_eq!(cli.choice(&modes)?, 1);
    /// cli.next_flag();
    /// assert!(cli.choice(&modes).unwrap_err().starts_with("--mode must be fast or safe, got slow"));
    /// # Ok::<(), String>(())
    /// ```
    pub fn choice<T: Copy>(&mut self, options: &[(&str, T)]) -> Result<T, String> {
        let flag = self.flag;
        let raw = self.raw_value()?;
        if let Some(&(_, v)) = options.iter().find(|(name, _)| *name == raw) {
            return Ok(v);
        }
        let names: Vec<&str> = options.iter().map(|(name, _)| *name).collect();
        let list = match names.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            Some((last, _)) => last.to_string(),
            None => String::new(),
        };
        Err(format!("{flag} must be {list}, got {raw}\n{}", self.usage))
    }

    /// The message for a flag nobody knows (or `-h`/`--help`: just the usage).
    pub fn unknown(&self, flag: &str) -> String {
        if flag == "-h" || flag == "--help" {
            self.usage.to_string()
        } else {
            format!("unknown argument {flag}\n{}", self.usage)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Cli;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn missing_and_bad_values_name_the_flag() {
        let a = args(&["--seed"]);
        let mut cli = Cli::new(&a, "USAGE");
        assert_eq!(cli.next_flag(), Some("--seed"));
        let e = cli.value::<u64>().unwrap_err();
        assert!(
            e.starts_with("--seed needs a value") && e.ends_with("USAGE"),
            "{e}"
        );

        let a = args(&["--seed", "x1"]);
        let mut cli = Cli::new(&a, "USAGE");
        cli.next_flag();
        let e = cli.value::<u64>().unwrap_err();
        assert!(e.starts_with("--seed \"x1\":"), "{e}");
        assert_eq!(cli.next_flag(), None);
    }

    #[test]
    fn a_choice_is_one_of_its_options_or_an_error_listing_them() {
        let a = args(&["--bed", "posts", "--bed", "sand", "--bed"]);
        let mut cli = Cli::new(&a, "USAGE");
        let beds = [("trench", 0), ("flat", 1), ("posts", 2)];
        cli.next_flag();
        assert_eq!(cli.choice(&beds), Ok(2));
        cli.next_flag();
        assert_eq!(
            cli.choice(&beds),
            Err("--bed must be trench, flat or posts, got sand\nUSAGE".to_string())
        );
        cli.next_flag();
        assert!(
            cli.choice(&beds)
                .unwrap_err()
                .starts_with("--bed needs a value")
        );
    }

    #[test]
    fn help_is_the_usage_and_unknown_flags_say_so() {
        let cli = Cli::new(&[], "USAGE");
        assert_eq!(cli.unknown("--help"), "USAGE");
        assert_eq!(cli.unknown("--bogus"), "unknown argument --bogus\nUSAGE");
    }
}
