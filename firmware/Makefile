# make host  : build/host/librip_core.so (the core for the emulator's --core c and the tests)
# make cross : build/cross/rip_nucleo_f446re.elf (core + NUCLEO-F446RE board support), sizes printed
# Every warning is an error in both builds.
CC ?= cc
CROSS ?= arm-none-eabi-
WARN = -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wno-sign-conversion
CORE_SRC = src/rip_core.c src/rip_framing.c
BSP_DIR = bsp/nucleo_f446re
BSP_SRC = $(BSP_DIR)/startup.c $(BSP_DIR)/board.c $(BSP_DIR)/main.c src/rip_tick.c
HDRS = include/rip_core.h include/rip_hal.h $(BSP_DIR)/stm32f446.h
OUT = build

.PHONY: all host cross clean
all: host cross

host: $(OUT)/host/librip_core.so

# src/host/: host-only helpers (the timing loop of benchmarks/perf_firmware.py).
$(OUT)/host/librip_core.so: $(CORE_SRC) src/host/rip_bench.c include/rip_core.h
	@mkdir -p $(dir $@)
	$(CC) $(WARN) -O2 -fPIC -shared -Iinclude -o $@ $(CORE_SRC) src/host/rip_bench.c -lm

MCU = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
cross: $(OUT)/cross/rip_nucleo_f446re.elf
	$(CROSS)size $<

$(OUT)/cross/rip_nucleo_f446re.elf: $(CORE_SRC) $(BSP_SRC) $(HDRS) $(BSP_DIR)/stm32f446re.ld
	@mkdir -p $(dir $@)
	$(CROSS)gcc $(WARN) $(MCU) -Os -ffunction-sections -fdata-sections -Iinclude -I$(BSP_DIR) \
	    -T $(BSP_DIR)/stm32f446re.ld -nostartfiles --specs=nano.specs -Wl,--gc-sections \
	    -Wl,-Map=$(OUT)/cross/rip_nucleo_f446re.map -o $@ $(CORE_SRC) $(BSP_SRC) -lm

clean:
	rm -rf $(OUT)
