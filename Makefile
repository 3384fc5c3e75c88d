# The two commands a new machine needs:  `make demo`  and  `make test`.
BUILD ?= build
DEMO_OUT ?= demo-out
JOBS ?= $(shell nproc)

.PHONY: setup configure build demo test clean

setup:
	bash scripts/setup.sh

configure: setup
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release

build: configure
	cmake --build $(BUILD) -j $(JOBS)

demo: build
	$(BUILD)/clients/regolith demo --out $(DEMO_OUT)

test: build
	ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

clean:
	rm -rf $(BUILD) $(DEMO_OUT)
