from evo0_eval.cli.entry import main

main()
