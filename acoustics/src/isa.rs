//! Which vector instructions the SIMD code (GS-PAT in f32, the field's lanes) is run with: each
//! such function is compiled for AVX-512, AVX2 and plain x86-64, and the variant chosen at run
//! time from what the CPU reports, so one binary runs on any x86-64 and uses the widest unit.

/// The instruction set SIMD code runs, found from what the CPU reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Isa(Level);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Level {
    Avx512,
    Avx2,
    Portable,
}

impl Isa {
    /// The widest instruction set this CPU has.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa(Level::Avx512);
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa(Level::Avx2);
            }
        }
        Isa(Level::Portable)
    }

    /// What this CPU has, detected once per process.
    pub fn current() -> Isa {
        static CURRENT: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *CURRENT.get_or_init(Isa::detect)
    }

    pub(crate) fn level(self) -> Level {
        self.0
    }

    /// Plain code for any CPU (what the binary was built for).
    pub fn portable() -> Isa {
        Isa(Level::Portable)
    }

    pub fn name(self) -> &'static str {
        match self.0 {
            Level::Avx512 => "avx512",
            Level::Avx2 => "avx2+fma",
            Level::Portable => "portable",
        }
    }
}

/// `$name(isa, args…)` runs `$fast(args…)` compiled for AVX-512 or AVX2 (with FMA) when `isa`
/// says the CPU has them, else `$portable(args…)`; the bodies are `#[inline(always)]`, so each
/// variant holds its own copy. (`$fast` and `$portable` are one function where the results must
/// not depend on the instruction set.)
macro_rules! variants {
    ($name:ident($($a:ident: $t:ty),*) -> $r:ty => $fast:expr, $portable:expr) => {
        fn $name(isa: $crate::isa::Isa, $($a: $t),*) -> $r {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
            fn avx512($($a: $t),*) -> $r {
                ($fast)($($a),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            fn avx2($($a: $t),*) -> $r {
                ($fast)($($a),*)
            }
            match isa.level() {
                // SAFETY: an Isa other than portable is made only by `Isa::detect`, once the
                // CPU has reported every feature these variants are compiled with.
                #[cfg(target_arch = "x86_64")]
                $crate::isa::Level::Avx512 => unsafe { avx512($($a),*) },
                // SAFETY: as above.
                #[cfg(target_arch = "x86_64")]
                $crate::isa::Level::Avx2 => unsafe { avx2($($a),*) },
                _ => ($portable)($($a),*),
            }
        }
    };
}
pub(crate) use variants;
