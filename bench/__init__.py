"""What the benchmark scripts under `benchmarks/` run: trials on Ray or serially (`runner`), committed
trial records (`records`), table cells and command lines (`common`), and one module per benchmark
(`ablation`, `compare`, `landscape`, `learning`), each with the `main` its script calls."""
