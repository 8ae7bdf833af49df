from exo_bench.cli import main

main()
