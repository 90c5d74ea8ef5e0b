from evo0_eval.cli.main import main

main()
