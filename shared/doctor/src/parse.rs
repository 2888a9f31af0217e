//! Parsers for the kernel's text formats: CPU lists, the kernel command line, `/proc/interrupts`
//! and the capability masks of `/proc/self/status`. Bad input is an error naming the text.

use std::collections::{BTreeMap, BTreeSet};

use thiserror::Error;

/// A CPU list that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("CPU list {text:?}: {reason}")]
pub struct CpuListError {
    pub text: String,
    pub reason: String,
}

/// Largest CPU number accepted (the config allows cores 0..=1023; kernels go to 8191).
pub const MAX_CPU: usize = 8191;

/// Parses a kernel CPU list (`0-3,5,8-11`, `0-7:2/4`, `all`, `N` for the last CPU; empty is
/// no CPU). `last_cpu` resolves `all` and `N` (the highest online CPU), when known.
pub fn cpu_list(text: &str, last_cpu: Option<usize>) -> Result<BTreeSet<usize>, CpuListError> {
    let fail = |reason: String| CpuListError {
        text: text.to_string(),
        reason,
    };
    let mut out = BTreeSet::new();
    let text_t = text.trim();
    if text_t.is_empty() {
        return Ok(out);
    }
    let number = |s: &str| -> Result<usize, CpuListError> {
        let v = if s == "N" {
            last_cpu.ok_or_else(|| fail("'N' needs the number of CPUs".into()))?
        } else {
            s.parse::<usize>()
                .map_err(|_| fail(format!("{s:?} is not a CPU number")))?
        };
        if v > MAX_CPU {
            return Err(fail(format!("CPU {v} is above {MAX_CPU}")));
        }
        Ok(v)
    };
    for part in text_t.split(',') {
        let part = part.trim();
        if part == "all" {
            let last = last_cpu.ok_or_else(|| fail("'all' needs the number of CPUs".into()))?;
            out.extend(0..=last);
            continue;
        }
        // a-b[:used/group]
        let (range, stride) = match part.split_once(':') {
            Some((r, s)) => (r, Some(s)),
            None => (part, None),
        };
        let (lo, hi) = match range.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let v = number(range)?;
                (v, v)
            }
        };
        if lo > hi {
            return Err(fail(format!("range {lo}-{hi} runs backwards")));
        }
        let (used, group) = match stride {
            None => (1, 1),
            Some(s) => {
                let (u, g) = s
                    .split_once('/')
                    .ok_or_else(|| fail(format!("{s:?}: expected used/group")))?;
                let u: usize = u
                    .parse()
                    .map_err(|_| fail(format!("{u:?} is not a number")))?;
                let g: usize = g
                    .parse()
                    .map_err(|_| fail(format!("{g:?} is not a number")))?;
                if u == 0 || g == 0 || u > g {
                    return Err(fail(format!("{u}/{g}: need 0 < used <= group")));
                }
                (u, g)
            }
        };
        for cpu in lo..=hi {
            if (cpu - lo) % group < used {
                out.insert(cpu);
            }
        }
    }
    Ok(out)
}

/// Formats a CPU set as a kernel CPU list (`0-3,5`); `-` for none.
pub fn format_cpus(cpus: &BTreeSet<usize>) -> String {
    if cpus.is_empty() {
        return "-".into();
    }
    let mut parts = Vec::new();
    let mut iter = cpus.iter().copied().peekable();
    while let Some(start) = iter.next() {
        let mut end = start;
        while iter.peek() == Some(&(end + 1)) {
            end += 1;
            iter.next();
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
    }
    parts.join(",")
}

/// The `key=value` parameters of a kernel command line; a bare `key` maps to `None`. Later
/// occurrences win, as in the kernel for these parameters. Quoted values are not split.
pub fn cmdline(text: &str) -> BTreeMap<String, Option<String>> {
    let mut out = BTreeMap::new();
    let mut token = String::new();
    let mut quoted = false;
    let mut tokens = Vec::new();
    for ch in text.chars() {
        match ch {
            '"' => quoted = !quoted,
            c if c.is_whitespace() && !quoted => {
                if !token.is_empty() {
                    tokens.push(std::mem::take(&mut token));
                }
            }
            c => token.push(c),
        }
    }
    if !token.is_empty() {
        tokens.push(token);
    }
    for t in tokens {
        // Everything after a bare `--` goes to init.
        if t == "--" {
            break;
        }
        match t.split_once('=') {
            Some((k, v)) => out.insert(k.to_string(), Some(v.to_string())),
            None => out.insert(t, None),
        };
    }
    out
}

/// The CPUs of `isolcpus=[flag,...,]list`: the flags (`nohz`, `domain`, `managed_irq`) are
/// dropped. Returns the CPUs and the flags.
pub fn isolcpus(
    value: &str,
    last_cpu: Option<usize>,
) -> Result<(BTreeSet<usize>, Vec<String>), CpuListError> {
    const FLAGS: [&str; 3] = ["nohz", "domain", "managed_irq"];
    let mut flags = Vec::new();
    let mut rest = value;
    loop {
        let (head, tail) = match rest.split_once(',') {
            Some((h, t)) => (h, Some(t)),
            None => (rest, None),
        };
        if FLAGS.contains(&head) {
            flags.push(head.to_string());
            match tail {
                Some(t) => rest = t,
                None => {
                    rest = "";
                    break;
                }
            }
        } else {
            break;
        }
    }
    Ok((cpu_list(rest, last_cpu)?, flags))
}

/// One numbered IRQ of `/proc/interrupts`: its count per CPU and its name (the last column).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IrqLine {
    pub irq: u32,
    pub counts: Vec<u64>,
    pub name: String,
}

/// The numbered IRQs of `/proc/interrupts` (the per-CPU rows like `LOC` are left out: they cannot
/// be moved). Lines that do not parse are skipped.
pub fn interrupts(text: &str) -> BTreeMap<u32, IrqLine> {
    let mut lines = text.lines();
    let cpus = lines
        .next()
        .map(|h| {
            h.split_whitespace()
                .filter(|c| c.starts_with("CPU"))
                .count()
        })
        .unwrap_or(0);
    let mut out = BTreeMap::new();
    for line in lines {
        let Some((head, rest)) = line.split_once(':') else {
            continue;
        };
        let Ok(irq) = head.trim().parse::<u32>() else {
            continue;
        };
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let counts: Vec<u64> = fields
            .iter()
            .take(cpus)
            .map_while(|f| f.parse().ok())
            .collect();
        let name = fields
            .iter()
            .skip(counts.len())
            .next_back()
            .map(|s| s.to_string())
            .unwrap_or_default();
        out.insert(irq, IrqLine { irq, counts, name });
    }
    out
}

/// Capability numbers the checks look at (`<linux/capability.h>`).
pub const CAP_NET_RAW: u32 = 13;
pub const CAP_IPC_LOCK: u32 = 14;
pub const CAP_SYS_NICE: u32 = 23;

/// The effective capability mask (`CapEff:`) of a `/proc/<pid>/status` text.
pub fn effective_capabilities(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
}

/// Whether capability `cap` is in `mask`.
pub fn has_capability(mask: u64, cap: u32) -> bool {
    cap < 64 && mask & (1 << cap) != 0
}

/// Bytes as `12.3 MiB`.
pub fn bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = n as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit < UNITS.len() - 1 {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &[usize]) -> BTreeSet<usize> {
        v.iter().copied().collect()
    }

    #[test]
    fn cpu_lists() {
        assert_eq!(cpu_list("0-3,5", None).unwrap(), set(&[0, 1, 2, 3, 5]));
        assert_eq!(cpu_list(" 7\n", None).unwrap(), set(&[7]));
        assert_eq!(cpu_list("", None).unwrap(), set(&[]));
        assert_eq!(cpu_list("0-7:2/4", None).unwrap(), set(&[0, 1, 4, 5]));
        assert_eq!(cpu_list("all", Some(3)).unwrap(), set(&[0, 1, 2, 3]));
        assert_eq!(cpu_list("2-N", Some(3)).unwrap(), set(&[2, 3]));
        for bad in ["x", "3-1", "1-", "0-3:0/4", "0-3:5/4", "99999", "all"] {
            let e = cpu_list(bad, None).unwrap_err();
            assert_eq!(e.text, bad);
            assert!(e.to_string().contains(bad), "{e}");
        }
        assert_eq!(format_cpus(&set(&[0, 1, 2, 5, 7, 8])), "0-2,5,7-8");
        assert_eq!(format_cpus(&set(&[])), "-");
    }

    #[test]
    fn command_lines() {
        let c = cmdline(
            "BOOT_IMAGE=/vmlinuz root=UUID=x ro quiet isolcpus=managed_irq,domain,2-3 nohz_full=2-3 rcu_nocbs \
             arg=\"a b\" isolcpus=1 -- --init-flag x=y",
        );
        assert_eq!(c["isolcpus"].as_deref(), Some("1"));
        assert_eq!(c["nohz_full"].as_deref(), Some("2-3"));
        assert_eq!(c["rcu_nocbs"], None);
        assert_eq!(c["arg"].as_deref(), Some("a b"));
        assert!(c.contains_key("quiet"));
        assert!(!c.contains_key("x"));
        let (cpus, flags) = isolcpus("managed_irq,domain,2-3", None).unwrap();
        assert_eq!(cpus, set(&[2, 3]));
        assert_eq!(flags, ["managed_irq", "domain"]);
        assert_eq!(isolcpus("1,3", None).unwrap().0, set(&[1, 3]));
        assert_eq!(isolcpus("domain", None).unwrap().0, set(&[]));
        assert!(isolcpus("domain,x", None).is_err());
    }

    #[test]
    fn proc_interrupts() {
        let text = "           CPU0       CPU1\n  \
                    0:         46          0   IO-APIC   2-edge      timer\n \
                    24:       1200        300   PCI-MSI 524288-edge      enp2s0\n\
                    NMI:          0          0   Non-maskable interrupts\n\
                    LOC:     123456     654321   Local timer interrupts\n";
        let irqs = interrupts(text);
        assert_eq!(irqs.len(), 2);
        assert_eq!(irqs[&24].counts, [1200, 300]);
        assert_eq!(irqs[&24].name, "enp2s0");
        assert_eq!(irqs[&0].name, "timer");
    }

    #[test]
    fn capabilities() {
        let status = "Name:\tx\nCapInh:\t0000000000000000\nCapEff:\t0000000000802000\n";
        let mask = effective_capabilities(status).unwrap();
        assert!(has_capability(mask, CAP_NET_RAW));
        assert!(has_capability(mask, CAP_SYS_NICE));
        assert!(!has_capability(mask, CAP_IPC_LOCK));
        assert!(!has_capability(mask, 64));
        assert_eq!(effective_capabilities("Name: x"), None);
        assert_eq!(effective_capabilities("CapEff:\tzz"), None);
    }

    #[test]
    fn byte_sizes() {
        assert_eq!(bytes(512), "512 B");
        assert_eq!(bytes(8 << 20), "8.0 MiB");
        assert_eq!(bytes(3 << 30), "3.0 GiB");
    }
}
