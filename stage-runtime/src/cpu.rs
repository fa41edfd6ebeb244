//! What the CPU is and what it offers, from `/proc/cpuinfo` (Linux): its model name for the
//! benchmarks' reports and the instruction sets that decide how the hand models run.

/// The CPU of this machine, as the kernel describes it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CpuInfo {
    /// Its model name ("unknown" when the kernel gives none).
    pub model: String,
    /// Its feature flags (those of the first processor listed; all cores are alike here).
    pub flags: Vec<String>,
}

impl CpuInfo {
    /// This machine's CPU (empty flags and "unknown" where `/proc/cpuinfo` cannot be read).
    pub fn this_machine() -> Self {
        Self::parse(&std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default())
    }

    /// Parses the text of `/proc/cpuinfo`.
    pub fn parse(text: &str) -> Self {
        let field = |name: &str| {
            text.lines().find_map(|l| {
                let (key, value) = l.split_once(':')?;
                (key.trim() == name).then(|| value.trim().to_owned())
            })
        };
        Self {
            model: field("model name").unwrap_or_else(|| "unknown".into()),
            flags: field("flags")
                .map(|f| f.split_whitespace().map(str::to_owned).collect())
                .unwrap_or_default(),
        }
    }

    /// Whether the CPU has feature `flag` (the kernel's name: `avx2`, `amx_bf16`, ...).
    pub fn has(&self, flag: &str) -> bool {
        self.flags.iter().any(|f| f == flag)
    }

    /// The feature by which the CPU computes in bfloat16 at full speed, if any: AMX's tiles
    /// first, then AVX512-BF16 (kernel names `amx_bf16`, `avx512_bf16`).
    pub fn bf16(&self) -> Option<&'static str> {
        ["amx_bf16", "avx512_bf16"].into_iter().find(|f| self.has(f))
    }

    /// The widest vector instructions the CPU has, as a short name for reports ("AMX",
    /// "AVX-512", "AVX2", ...).
    pub fn vector_isa(&self) -> &'static str {
        [
            ("amx_tile", "AMX"),
            ("avx512f", "AVX-512"),
            ("avx2", "AVX2"),
            ("sse4_2", "SSE4.2"),
        ]
        .into_iter()
        .find(|(flag, _)| self.has(flag))
        .map_or("baseline x86-64", |(_, name)| name)
    }

    /// What the benchmarks' reports say of the CPU: `{"cpu", "vector_isa", "bf16"}`.
    pub fn summary(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut m = serde_json::Map::new();
        m.insert("cpu".into(), self.model.clone().into());
        m.insert("vector_isa".into(), self.vector_isa().into());
        m.insert("bf16".into(), self.bf16().into());
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPYC: &str = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC\n\
                        flags\t\t: fpu sse4_2 avx avx2 fma\n\nprocessor\t: 1\nmodel name\t: AMD EPYC\n";
    const XEON: &str = "model name\t: Intel(R) Xeon(R) Platinum 8480+\n\
                        flags\t\t: sse4_2 avx2 avx512f avx512_bf16 amx_bf16 amx_tile amx_int8\n";

    #[test]
    fn it_reads_the_model_and_the_flags_of_a_cpuinfo() {
        let epyc = CpuInfo::parse(EPYC);
        assert_eq!(epyc.model, "AMD EPYC");
        assert!(epyc.has("avx2") && !epyc.has("avx512f") && !epyc.has("avx5"));
        assert_eq!(epyc.bf16(), None);
        assert_eq!(epyc.vector_isa(), "AVX2");
        let xeon = CpuInfo::parse(XEON);
        assert_eq!(xeon.model, "Intel(R) Xeon(R) Platinum 8480+");
        assert_eq!(xeon.bf16(), Some("amx_bf16"));
        assert_eq!(xeon.vector_isa(), "AMX");
        let nothing = CpuInfo::parse("");
        assert_eq!((nothing.model.as_str(), nothing.flags.len()), ("unknown", 0));
    }

    #[test]
    fn its_summary_names_the_cpu_its_vector_isa_and_bf16() {
        let summary = |text| serde_json::Value::from(CpuInfo::parse(text).summary());
        assert_eq!(
            summary(XEON),
            serde_json::json!({"cpu": "Intel(R) Xeon(R) Platinum 8480+", "vector_isa": "AMX", "bf16": "amx_bf16"})
        );
        assert_eq!(
            summary(EPYC),
            serde_json::json!({"cpu": "AMD EPYC", "vector_isa": "AVX2", "bf16": null})
        );
    }

    #[test]
    fn this_machine_is_read_without_failing() {
        let cpu = CpuInfo::this_machine();
        assert!(!cpu.model.is_empty());
    }
}
