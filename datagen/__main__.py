from datagen._entry import main

main()
